"""Feature lines (Lifting Lines and Tone, supplemental S1): event-preserving continuation of
auxiliary paths (``transport``) and image-space line stencils and sample counts (``stencil``).

Pure numpy, float64. The submodules are imported explicitly (``from nlnrc_style.lines import
transport``); this file imports nothing so that it can never take part in an import cycle.
"""

"""The neural radiance cache (PyTorch, CPU): features, tiny-cuda-nn-style encodings, MLP, loss,
EMA, checkpoints. Implements the renderer's ``RadianceCache`` protocol (``query``)."""

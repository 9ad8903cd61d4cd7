"""A checkpoint from someone else cannot run code when it is loaded."""

import os

import pytest
import torch

from cache.model import load_checkpoint
from nlnrc_style.errors import ConfigError


class _Payload:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):  # unpickling this calls open(marker, "w"): code run by the loader
        return (open, (self.marker, "w"))


def test_crafted_pickle_checkpoint_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    ck = tmp_path / "evil.ckpt"
    torch.save({"format": "nlnrc-style-cache-1", "model": _Payload(str(marker))}, ck)
    with pytest.raises(ConfigError, match="cannot read checkpoint"):
        load_checkpoint(str(ck))
    assert not os.path.exists(marker)

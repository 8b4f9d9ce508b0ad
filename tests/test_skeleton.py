"""bodycast.skeleton: the one body limit agrees with every place that enforces it."""
import json
from pathlib import Path

from bodycast import skelcodec
from bodycast.skeleton import MAX_BODIES, N_JOINTS, PARENTS

SCHEMAS = Path(__file__).resolve().parents[1] / "schemas"


def test_the_bodies_schema_allows_exactly_max_bodies():
    schema = json.loads((SCHEMAS / "bodies.json").read_text())
    assert schema["fields"]["bodies"]["max_items"] == MAX_BODIES


def test_the_codec_refuses_a_body_number_past_the_limit():
    import numpy as np
    import pytest
    enc = skelcodec.Encoder()
    body = {"body_number": MAX_BODIES, "position_m": np.zeros((N_JOINTS, 3), np.float32)}
    with pytest.raises(ValueError, match=f"0..{MAX_BODIES - 1}"):
        enc.encode(body, 0)


def test_parents_cover_every_joint():
    assert len(PARENTS) == N_JOINTS

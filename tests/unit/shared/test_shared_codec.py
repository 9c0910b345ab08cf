from __future__ import annotations

import datetime as dt

import numpy as np
import pytest
from campus_shared.codec import decode, decode_embeddings, encode, encode_embeddings, peek_field
from campus_shared.errors import MessageError
from campus_shared.schemas.v1 import StatusMessage
from campus_shared.topics import ANY, TopicTree
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp


@given(
    hnp.arrays(
        np.float32,
        st.tuples(st.integers(1, 5), st.integers(1, 16)),
        elements=st.floats(-60000, 60000, width=32),
    )
)
def test_embedding_round_trip_is_float16_exact(vectors: np.ndarray) -> None:
    back = decode_embeddings(encode_embeddings(vectors), vectors.shape[1], vectors.shape[0])
    np.testing.assert_array_equal(back, vectors.astype(np.float16).astype(np.float32))


def test_embedding_is_little_endian_float16() -> None:
    import base64

    raw = base64.b64decode(encode_embeddings(np.array([1.0, -2.0], dtype=np.float32)))
    assert raw == np.array([1.0, -2.0], dtype="<f2").tobytes()


def test_embedding_errors() -> None:
    good = encode_embeddings(np.zeros((2, 8), dtype=np.float32))
    with pytest.raises(ValueError, match="does not hold"):
        decode_embeddings(good, 3)
    with pytest.raises(ValueError, match="expected 3"):
        decode_embeddings(good, 8, 3)
    with pytest.raises(ValueError, match="base64"):
        decode_embeddings("not base64!!", 8)
    with pytest.raises(ValueError, match="NaN"):
        decode_embeddings(encode_embeddings(np.array([np.nan, 1.0])), 2)


def test_peek_field() -> None:
    assert peek_field(b'{"config": {"revision": 4}}', "config", "revision") == 4
    assert peek_field(b"not json", "config") is None
    assert peek_field(b'{"config": 3}', "config", "revision") is None


def _status(service: str, instance: str) -> bytes:
    return encode(
        StatusMessage(
            captured_at=dt.datetime(2026, 1, 1, tzinfo=dt.UTC),
            producer=f"{service}/{instance}",
            service=service,
            instance=instance,
            state="degraded",
        )
    )


def test_status_must_name_the_service_instance_of_its_topic() -> None:
    """A status speaks only for the service instance whose topic it came on (attack 3 of issue 14)."""
    t = TopicTree()
    own = t.status("detector", "cam1")
    assert decode(t.status(ANY, ANY), _status("detector", "cam1"), topic_name=own.name).service == "detector"
    for service, instance in (("reid", "reid-1"), ("tracker", "cam2"), ("detector", "cam2")):
        with pytest.raises(MessageError, match="does not match the topic's 'detector'/'cam1'"):
            decode(t.status(ANY, ANY), _status(service, instance), topic_name=own.name)
    # without a concrete topic name (a filter) there is nothing to compare with
    assert decode(t.status(ANY, ANY), _status("reid", "reid-1")).instance == "reid-1"

"""Text encoders (gmd_ros.models.text): hashing, the cache, MiniLM offline, unknown names, the
side features, the clauses, CLIP's token context."""
import os

import pytest
import torch

from gmd_ros.models.text import HashingTextEncoder, TextEncoderError, get_text_encoder


def test_hashing_encoder_deterministic_and_cached():
    e = get_text_encoder("hashing-32")
    assert e.name == "hashing-32" and e.dim == 32 and get_text_encoder("hashing-32") is e
    a = e.encode(["a person walks", "a person runs", "a person walks"])
    assert a.shape == (3, 32) and torch.equal(a[0], a[2])
    assert torch.allclose(a.norm(dim=1), torch.ones(3))
    assert torch.equal(HashingTextEncoder(32).encode(["a person walks"])[0], a[0])
    assert "a person runs" in e._cache


def test_a_call_with_more_new_texts_than_the_cache_holds_returns_every_row():
    e = HashingTextEncoder(16, cache_size=2)
    e.encode(["a", "b"])
    texts = ["c", "d", "e", "a", "c"]  # "a" was cached; the new texts evict it during the call
    assert torch.equal(e.encode(texts), HashingTextEncoder(16).encode(texts))
    assert len(e._cache) == 2


def test_clauses_split_a_caption_where_it_joins_its_events():
    from gmd_ros.models.text import clauses
    assert clauses("a man walks and then halts") == ("a man walks", "halts")
    assert clauses("someone walks forward, then comes to a stop") == ("someone walks forward", "comes to a stop")
    assert clauses("a woman jogs before she stops, and then walks on") == ("a woman jogs", "walks on")
    assert clauses("a person walks forward.") == ("a person walks forward", "a person walks forward")


def test_clauses_encoder_appends_the_first_and_last_clause_embeddings():
    from gmd_ros.models.text import text_dim
    e = get_text_encoder("hashing-16+sides10+clauses")
    h = get_text_encoder("hashing-16")
    assert e.name == "hashing-16+sides10+clauses" and text_dim(e.name) == 16 + 3 + 32
    v = e.encode(["a person walks to the left and then stops"])[0]
    assert v.shape == (51,)
    assert torch.equal(v[:19], get_text_encoder("hashing-16+sides10").encode(["a person walks to the left and then stops"])[0])
    assert torch.equal(v[19:35], h.encode(["a person walks to the left"])[0])
    assert torch.equal(v[35:], h.encode(["stops"])[0])


def test_unknown_and_missing_encoders_raise():
    with pytest.raises(TextEncoderError):
        get_text_encoder("word2vec")
    try:
        import clip  # noqa: F401
        have = True
    except ImportError:
        try:
            import open_clip  # noqa: F401
            have = True
        except ImportError:
            have = False
    if not have:
        with pytest.raises(TextEncoderError, match="clip"):
            get_text_encoder("clip-ViT-B/32")


def test_minilm_offline():
    os.environ["HF_HUB_OFFLINE"] = "1"
    e = get_text_encoder("all-MiniLM-L6-v2")
    v = e.encode(["a person walks forward", "someone is walking ahead", "a man plays the violin"])
    assert v.shape == (3, 384) and e.dim == 384
    sim = v @ v.T
    assert sim[0, 1] > sim[0, 2]


def test_side_features_name_the_sides_and_scale_with_the_encoder_name():
    from gmd_ros.models.text import SIDE_DIM, get_text_encoder, side_features, text_dim
    assert side_features("a person sidesteps to the left").tolist() == [1.0, 0.0, 1.0]
    assert side_features("someone walks in a curve to the right").tolist() == [0.0, 1.0, -1.0]
    assert side_features("a person curves right and then left").tolist() == [1.0, 1.0, -1.0]
    assert side_features("a person walks forward").tolist() == [0.0, 0.0, 0.0]
    one, ten = get_text_encoder("hashing-16+sides"), get_text_encoder("hashing-16+sides10")
    assert one.dim == ten.dim == text_dim("hashing-16+sides10") == 16 + SIDE_DIM
    a, b = one.encode(["a person turns right"]), ten.encode(["a person turns right"])
    assert a[0, :16].tolist() == b[0, :16].tolist()  # the sentence part is the base encoder's
    assert b[0, 16:].tolist() == [0.0, 10.0, -10.0] and a[0, 16:].tolist() == [0.0, 1.0, -1.0]


def test_clip_context_is_22_tokens_zero_padded_to_77():
    """Token-id logic only: CLIP's tokenizer and weights are not installed here."""
    from gmd_ros.models.text import CLIP_CONTEXT_LENGTH, clip_context_tokens, get_text_encoder, TextEncoderError

    SOT, EOT = 49406, 49407
    short = [SOT, 320, 2533, 3941, EOT]
    exact = [SOT] + list(range(1000, 1020)) + [EOT]  # 20 text tokens fit
    long = [SOT] + list(range(2000, 2030)) + [EOT]   # 30 text tokens: cut to 20
    rows = torch.zeros(3, 77, dtype=torch.long)
    for r, toks in enumerate((short, exact, long)):
        rows[r, :len(toks)] = torch.tensor(toks)
    out = clip_context_tokens(rows)
    assert CLIP_CONTEXT_LENGTH == 22 and out.shape == (3, 77)
    assert out[0, :5].tolist() == short and not out[0, 5:].any()
    assert out[1, :22].tolist() == exact and not out[1, 22:].any()
    assert out[2, :22].tolist() == long[:21] + [EOT] and not out[2, 22:].any()
    with pytest.raises(TextEncoderError, match="CLIP setting"):
        get_text_encoder("hashing-16", context_length=22)

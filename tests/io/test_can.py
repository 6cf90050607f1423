import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from palpate.io.can import DROP_REASONS, SkinId, decode_frames, encode_samples

samples_st = st.integers(0, 40).flatmap(lambda n: arrays(np.uint8, (n, 12)))
skins = st.builds(SkinId, board=st.integers(0, 15), triangle=st.integers(0, 15),
                  classes=st.just((3, 4)))  # fmt: skip


@given(samples_st, skins, st.sampled_from([3, 4]), st.sampled_from([6, 8]))
def test_valid_taxel_values_round_trip(samples, skin, message_class, tail_dlc):
    messages = encode_samples(samples, skin, message_class=message_class, tail_dlc=tail_dlc,
                              start_s=5.0)  # fmt: skip
    assert len(messages) == 2 * len(samples)
    decoded = decode_frames(messages, skin)
    np.testing.assert_array_equal(decoded.samples, samples)
    np.testing.assert_allclose(decoded.timestamps, 5.0 + 0.02 * np.arange(len(samples)) + 2e-4)
    assert sum(decoded.dropped.values()) == 0 and set(decoded.dropped) == set(DROP_REASONS)


def test_the_frames_are_the_documented_ones():
    head, tail = encode_samples(np.arange(12, dtype=np.uint8)[None], SkinId(), tail_dlc=6)
    assert head.arbitration_id == 0x4E0 and tail.arbitration_id == 0x4E0
    assert bytes(head.data) == bytes([0x40, 0, 1, 2, 3, 4, 5, 6]) and head.dlc == 8
    assert bytes(tail.data) == bytes([0xC0, 7, 8, 9, 10, 11]) and tail.dlc == 6
    classic = encode_samples(np.zeros((1, 12), np.uint8), SkinId(triangle=2), message_class=3)
    assert classic[0].arbitration_id == 0x3E2 and classic[1].dlc == 8


frames = st.builds(
    lambda i, data, t, ext, remote, error: can.Message(
        arbitration_id=i, data=data, timestamp=t, is_extended_id=ext,
        is_remote_frame=remote and not error, is_error_frame=error,
    ),
    st.sampled_from([0x3E0, 0x4E0, 0x4E1, 0x123, 0x7FF]), st.binary(max_size=8),
    st.floats(0, 10), st.booleans(), st.booleans(), st.booleans(),
)  # fmt: skip


@settings(max_examples=300)
@given(samples_st, st.lists(frames, max_size=30), st.randoms(use_true_random=False))
def test_no_stream_crashes_the_decoder_or_yields_a_sample_never_sent(samples, noise, rng):
    """Valid frames, dropped, duplicated and shuffled at random, among random frames of the
    fingertip's and other ids: decoding never raises, and every sample decoded from valid frames
    alone is one of those sent."""
    valid = encode_samples(samples)
    kept = [m for m in valid if rng.random() > 0.2]
    kept += [m for m in kept if rng.random() < 0.1]  # duplicates
    if kept and rng.random() < 0.5:
        i, j = rng.randrange(len(kept)), rng.randrange(len(kept))
        kept[i], kept[j] = kept[j], kept[i]
    decoded = decode_frames(kept)
    sent = {bytes(s) for s in samples}
    assert all(bytes(s) in sent for s in decoded.samples)
    assert decoded.samples.dtype == np.uint8 and decoded.samples.shape[1:] == (12,)
    assert np.all(np.diff(decoded.timestamps) >= 0)
    mixed = list(kept) + list(noise)
    rng.shuffle(mixed)
    anything = decode_frames(mixed)  # must not raise
    assert len(anything.samples) == len(anything.timestamps)
    assert all(v >= 0 for v in anything.dropped.values())


def test_each_kind_of_bad_frame_is_counted():
    a, b, c, d = (np.full((1, 12), v, np.uint8) for v in (10, 20, 30, 40))
    ha, ta = encode_samples(a, start_s=0.0)
    hb, _ = encode_samples(b, start_s=1.0)
    hc, tc = encode_samples(c, start_s=2.0)
    hd, _ = encode_samples(d, start_s=4.0)

    def frame(data, t, arbitration_id=0x4E0, extended=False):
        return can.Message(arbitration_id=arbitration_id, data=data, timestamp=t,
                           is_extended_id=extended)  # fmt: skip

    short = frame(bytes([0x40, 1, 2]), 3.0)
    garbled = frame(bytes([0x17] * 8), 3.1)
    late = frame(bytes(tc.data), 1.5)
    other = frame(bytes(ha.data), 3.2, arbitration_id=0x4E3)
    extended = frame(bytes(ha.data), 3.3, extended=True)  # another frame with the same number
    stream = [ta, ha, ha, ta, hb, hc, tc, late, short, garbled, other, extended, hd]
    decoded = decode_frames(stream)
    np.testing.assert_array_equal(decoded.samples, np.concatenate([a, c]))
    assert decoded.dropped == {"orphan_tail": 1, "duplicate": 1, "missing_tail": 2,
                               "out_of_order": 1, "bad_dlc": 1, "bad_header": 1,
                               "bad_frame": 0}  # fmt: skip


def test_a_head_pairs_only_with_a_tail_of_its_id_in_time_and_fd_frames_are_refused():
    sample = np.arange(12, dtype=np.uint8)[None]
    (h3, t3), (h4, t4) = (encode_samples(sample, message_class=c, start_s=0.0) for c in (3, 4))
    across = decode_frames([h3, t4])  # one sample's head, another class's tail
    assert len(across.samples) == 0 and across.dropped["orphan_tail"] == 1
    stamped = can.Message(arbitration_id=h4.arbitration_id, data=h4.data, timestamp=float("nan"),
                          is_extended_id=False)  # fmt: skip
    later = can.Message(arbitration_id=t4.arbitration_id, data=t4.data, timestamp=100.0,
                        is_extended_id=False)  # fmt: skip
    nan = decode_frames([stamped, later])
    assert len(nan.samples) == 0 and nan.dropped["bad_frame"] == 1
    fd = [can.Message(arbitration_id=m.arbitration_id, data=m.data, timestamp=m.timestamp,
                      is_extended_id=False, is_fd=True) for m in (h4, t4)]  # fmt: skip
    refused = decode_frames(fd)
    assert len(refused.samples) == 0 and refused.dropped["bad_frame"] == 2
    np.testing.assert_array_equal(decode_frames([h3, t3]).samples, sample)


def test_encoder_refuses_what_the_fingertip_cannot_send():
    with pytest.raises(ValueError, match="shape"):
        encode_samples(np.zeros((3, 11), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        encode_samples(np.zeros((3, 12)))
    with pytest.raises(ValueError, match="tail_dlc"):
        encode_samples(np.zeros((1, 12), np.uint8), tail_dlc=7)


def test_a_tail_too_long_after_its_head_is_not_paired_with_it():
    (h0, _), (_, t1) = (encode_samples(np.full((1, 12), v, np.uint8), start_s=0.02 * v)
                        for v in (0, 1))  # fmt: skip
    decoded = decode_frames([h0, t1])  # t1 belongs to the next sample, 20 ms on
    assert len(decoded.samples) == 0
    assert decoded.dropped["missing_tail"] == 1 and decoded.dropped["orphan_tail"] == 1
    assert len(decode_frames([h0, t1], max_gap_s=0.05).samples) == 1


def test_a_simulated_fingertips_taps_cross_a_virtual_bus():
    import jax

    from palpate.io.can import publish
    from palpate.world import EdgePose, SimulatedFingertip

    tap = np.asarray(SimulatedFingertip().tap(jax.random.PRNGKey(0), EdgePose(80.0, 0.0)))
    with (can.Bus(interface="virtual", channel="fingertip", preserve_timestamps=True) as sender,
          can.Bus(interface="virtual", channel="fingertip") as receiver):  # fmt: skip
        assert publish(sender, tap, SkinId(triangle=3)) == 200
        received = [receiver.recv(timeout=1.0) for _ in range(200)]
    decoded = decode_frames(received, SkinId(triangle=3))
    np.testing.assert_array_equal(decoded.samples, tap)
    assert sum(decoded.dropped.values()) == 0


@pytest.mark.parametrize(
    "fields, says",
    [({"board": 16}, r"board must be in \[0, 15\], got 16"),
     ({"board": -1}, r"board must be in \[0, 15\], got -1"),
     ({"triangle": 16}, r"triangle must be in \[0, 15\]"),
     ({"classes": (3, 8)}, r"message class must be in \[0, 7\], got 8"),
     ({"board": 1.5}, "board must be an integer, got 1.5"),
     ({"classes": ()}, "at least one message class")],
)  # fmt: skip
def test_a_skin_id_outside_its_fields_is_refused(fields, says):
    with pytest.raises(ValueError, match=says):
        SkinId(**fields)
    with pytest.raises(ValueError, match=says):
        SkinId()._replace(**fields)
    assert SkinId(np.int64(15), 15, [0, 7]).arbitration_ids() == {0x0FF, 0x7FF}

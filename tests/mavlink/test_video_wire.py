"""The video link's wire format (flocking.mavlink.video): frames cut into datagrams under the
UDP limit and put back together; loss, lateness, corruption and another vehicle's frames are
counted and dropped, never raised."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flocking.base.errors import UsageError
from flocking.mavlink import video


def _image(rng, w=160, h=120):
    return rng.integers(0, 256, size=(h, w), dtype=np.uint8)


@pytest.mark.parametrize("size", [(160, 120), (320, 240), (7, 3), (1400, 1), (1401, 1)])
def test_a_frame_comes_back_whole_in_any_order(size):
    rng = np.random.default_rng(1)
    img = _image(rng, *size)
    grams = video.encode_frame(img, 3, 41, 123_456, 90.0)
    assert len(grams) == video.chunks_of(*size)
    assert max(len(g) for g in grams) <= 1472  # one Ethernet MTU, no IP fragments
    assert sum(len(g) for g in grams) == video.frame_bytes(*size)
    rx = video.FrameAssembler(3)
    order = rng.permutation(len(grams))
    got = [rx.push(grams[k]) for k in order]
    assert all(g is None for g in got[:-1])
    fr = got[-1]
    assert fr is not None and fr.frame_id == 41 and fr.time_boot_ms == 123_456
    assert fr.hfov_deg == 90.0 and np.array_equal(fr.image, img)
    assert rx.counts.frames == 1 and rx.counts.corrupt == rx.counts.lost == 0


def test_the_byte_rate_of_the_default_camera():
    per_frame = 160 * 120 + 28 * 14
    assert video.frame_bytes(160, 120) == per_frame
    assert video.byte_rate(160, 120, 30.0) == pytest.approx(30.0 * per_frame)


def test_a_lost_datagram_loses_its_frame_only():
    rng = np.random.default_rng(2)
    rx = video.FrameAssembler(1)
    g0 = video.encode_frame(_image(rng), 1, 0, 0, 90.0)
    g1 = video.encode_frame(_image(rng), 1, 1, 33, 90.0)
    for g in g0[:-1] + g1:
        fr = rx.push(g)
    assert fr is not None and fr.frame_id == 1
    assert rx.counts.lost == 1 and rx.counts.frames == 1
    assert rx.push(g0[-1]) is None  # frame 0's last chunk, after frame 1: late
    assert rx.counts.late == 1


def test_corrupt_and_foreign_datagrams_are_dropped():
    rng = np.random.default_rng(3)
    rx = video.FrameAssembler(2)
    grams = video.encode_frame(_image(rng), 2, 5, 10, 90.0)
    bad = bytearray(grams[0])
    bad[100] ^= 0x01  # one bit of the image flipped: the CRC catches it
    assert rx.push(bytes(bad)) is None
    assert rx.push(grams[1][:20]) is None  # truncated header
    assert rx.push(grams[1][:-1]) is None  # truncated chunk
    other = video.encode_frame(_image(rng), 9, 5, 10, 90.0)
    assert all(rx.push(g) is None for g in other)
    assert rx.counts.corrupt == 3 and rx.counts.foreign == len(other)
    for g in grams[1:]:
        assert rx.push(g) is None  # chunk 0 never came intact
    assert rx.push(grams[0]) is not None


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=1600))
def test_random_bytes_never_raise(data):
    rx = video.FrameAssembler(1)
    assert rx.push(data) is None
    assert rx.counts.datagrams == 1


@pytest.mark.parametrize("text", ["", "nohost", ":15600", "127.0.0.1:0", "127.0.0.1:65536",
                                  "127.0.0.1:x", "a:b:1", 15600])  # fmt: skip
def test_bad_addresses_are_one_line(text):
    with pytest.raises(UsageError, match="vehicle\\[0\\].video"):
        video.parse_address(text, "vehicle[0].video")


def test_an_address():
    assert video.parse_address("127.0.0.1:15600", "x") == ("127.0.0.1", 15600)


def test_a_sender_that_starts_again_is_followed_after_a_few_frames():
    rng = np.random.default_rng(4)
    rx = video.FrameAssembler(1)
    for g in video.encode_frame(_image(rng), 1, 5000, 0, 90.0):
        rx.push(g)
    got = []
    for fid in range(video.RESTART_AFTER + 2):  # frame ids from 0 again
        for g in video.encode_frame(_image(rng), 1, fid, 10 * fid, 90.0):
            fr = rx.push(g)
            if fr is not None:
                got.append(fr.frame_id)
    # RESTART_AFTER frames' worth dropped as late, then the next datagram is taken
    assert got == [video.RESTART_AFTER, video.RESTART_AFTER + 1]
    assert rx.counts.late == video.RESTART_AFTER * 14 + 1

"""SparseImage, over, serial compositing and frame splitting (no MPI)."""

from __future__ import annotations

import numpy as np
import pytest

from cluster.compositing import (
    EMPTY_RECT,
    SparseImage,
    composite_serial,
    over,
    split_rect,
)

SHAPE = (13, 17)


def random_sparse(rng: np.random.Generator, shape=SHAPE, opaque: bool = False) -> SparseImage:
    height, width = shape
    w = int(rng.integers(1, width + 1))
    h = int(rng.integers(1, height + 1))
    x0 = int(rng.integers(0, width - w + 1))
    y0 = int(rng.integers(0, height - h + 1))
    alpha = np.ones((h, w, 1)) if opaque else rng.uniform(0, 1, (h, w, 1))
    rgb = rng.uniform(0, 1, (h, w, 3)) * alpha
    return SparseImage(shape, (x0, y0, w, h), np.concatenate([rgb, alpha], axis=2))


def over_full(front: np.ndarray, back: np.ndarray) -> np.ndarray:
    """The premultiplied over on whole float64 frames: the reference."""
    front = front.astype(np.float64)
    return front + (1.0 - front[..., 3:4]) * back.astype(np.float64)


def test_over_matches_full_frame_formula() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        a, b = random_sparse(rng), random_sparse(rng)
        got = over(a, b)
        np.testing.assert_allclose(got.to_full(), over_full(a.to_full(), b.to_full()), atol=1e-6)


def test_over_rect_is_union() -> None:
    a = SparseImage(SHAPE, (1, 2, 3, 4), np.full((4, 3, 4), 0.5, np.float32))
    b = SparseImage(SHAPE, (10, 0, 5, 2), np.full((2, 5, 4), 0.25, np.float32))
    assert over(a, b).rect == (1, 0, 14, 6)
    assert over(b, a).rect == (1, 0, 14, 6)


def test_over_is_associative() -> None:
    rng = np.random.default_rng(2)
    for _ in range(20):
        a, b, c = (random_sparse(rng) for _ in range(3))
        left = over(over(a, b), c)
        right = over(a, over(b, c))
        assert left.rect == right.rect
        np.testing.assert_allclose(left.to_full(), right.to_full(), atol=1e-6)


def test_over_identities() -> None:
    rng = np.random.default_rng(3)
    a = random_sparse(rng)
    empty = SparseImage.empty(SHAPE)
    zeros = SparseImage.from_full(np.zeros((*SHAPE, 4), np.float32))
    np.testing.assert_array_equal(over(a, empty).to_full(), a.to_full())
    np.testing.assert_array_equal(over(empty, a).to_full(), a.to_full())
    np.testing.assert_array_equal(over(zeros, a).to_full(), a.to_full())
    np.testing.assert_array_equal(over(a, zeros).to_full(), a.to_full())
    # An opaque front hides the back wherever it covers.
    front = random_sparse(rng, opaque=True)
    x0, y0, w, h = front.rect
    got = over(front, a).to_full()[y0 : y0 + h, x0 : x0 + w]
    np.testing.assert_allclose(got, front.data, atol=1e-7)


def test_over_rejects_different_frames() -> None:
    with pytest.raises(ValueError, match="frames differ"):
        over(SparseImage.empty((2, 2)), SparseImage.empty((3, 2)))


def test_full_round_trip_and_crop() -> None:
    rng = np.random.default_rng(4)
    frame = rng.uniform(0, 1, (*SHAPE, 4)).astype(np.float32)
    image = SparseImage.from_full(frame)
    assert image.rect == (0, 0, SHAPE[1], SHAPE[0])
    np.testing.assert_array_equal(image.to_full(), frame)
    part = image.crop((3, 4, 5, 6))
    assert part.rect == (3, 4, 5, 6)
    np.testing.assert_array_equal(part.data, frame[4:10, 3:8])
    # Cropping clips to the image's own rect and to the frame.
    clipped = part.crop((6, 8, 100, 100))
    assert clipped.rect == (6, 8, 2, 2)
    np.testing.assert_array_equal(clipped.data, frame[8:10, 6:8])
    assert part.crop((0, 0, 3, 3)).rect == EMPTY_RECT
    assert part.crop((0, 0, 0, 5)).is_empty


def test_bounding_finds_non_empty_pixels() -> None:
    frame = np.zeros((*SHAPE, 4), np.float32)
    frame[5, 2] = [0.1, 0, 0, 0.5]
    frame[9, 11] = [0, 0, 0.3, 0]  # colour at zero alpha (emission) still counts
    box = SparseImage.from_full(frame).bounding()
    assert box.rect == (2, 5, 10, 5)
    np.testing.assert_array_equal(box.to_full(), frame)
    assert SparseImage.from_full(frame).bounding(threshold=0.35).rect == (2, 5, 1, 1)
    assert SparseImage.from_full(np.zeros((*SHAPE, 4), np.float32)).bounding().is_empty
    assert SparseImage.empty(SHAPE).bounding().is_empty


def test_bounding_of_crop_keeps_pixels() -> None:
    rng = np.random.default_rng(5)
    for _ in range(10):
        image = random_sparse(rng)
        region = (4, 3, 7, 6)
        expected = np.zeros((*SHAPE, 4), np.float32)
        expected[3:9, 4:11] = image.to_full()[3:9, 4:11]
        np.testing.assert_array_equal(image.crop(region).bounding().to_full(), expected)


@pytest.mark.parametrize(
    ("rect", "data_shape", "message"),
    [
        ((0, 0, 20, 2), (2, 20, 4), "outside"),
        ((-1, 0, 2, 2), (2, 2, 4), "outside"),
        ((0, 0, 2, 3), (2, 2, 4), "data shape"),
        ((0, 0, 2, 2), (2, 2, 3), "data shape"),
        ((0, 0, -1, 2), (0, 2, 4), ">= 0"),
        ((0, 0, 2), (2, 2, 4), "x0, y0, w, h"),
    ],
)
def test_bad_sparse_images_are_rejected(rect, data_shape, message) -> None:
    with pytest.raises(ValueError, match=message):
        SparseImage(SHAPE, rect, np.zeros(data_shape, np.float32))


def test_data_is_float32() -> None:
    image = SparseImage((1, 1), (0, 0, 1, 1), np.ones((1, 1, 4), np.float16))
    assert image.data.dtype == np.float32


def test_composite_serial_matches_back_to_front_loop() -> None:
    rng = np.random.default_rng(6)
    images = [random_sparse(rng) for _ in range(6)]
    order = [3, 0, 5, 1, 4, 2]
    # Reference: paint back to front in float64 ("under" the other way round).
    acc = np.zeros((*SHAPE, 4))
    for brick in reversed(order):
        acc = over_full(images[brick].to_full(), acc)
    np.testing.assert_allclose(composite_serial(images, order).to_full(), acc, atol=1e-6)
    as_dict = dict(enumerate(images))
    np.testing.assert_array_equal(
        composite_serial(as_dict, order).to_full(), composite_serial(images, order).to_full()
    )


def test_composite_serial_errors() -> None:
    with pytest.raises(ValueError, match="brick 7"):
        composite_serial({0: SparseImage.empty(SHAPE)}, [0, 7])
    with pytest.raises(ValueError, match="empty"):
        composite_serial([], [])


@pytest.mark.parametrize("shape", [(1, 1), (503, 509), (1, 997), (7, 3), (2, 2)])
@pytest.mark.parametrize("parts", [1, 2, 3, 4, 5, 6, 7, 8, 9])
def test_split_rect_partitions_the_frame(shape, parts) -> None:
    height, width = shape
    tiles = split_rect((0, 0, width, height), parts)
    assert len(tiles) == parts
    cover = np.zeros(shape, np.int32)
    for x0, y0, w, h in tiles:
        assert w >= 0 and h >= 0
        cover[y0 : y0 + h, x0 : x0 + w] += 1
    assert (cover == 1).all()
    areas = [w * h for _, _, w, h in tiles]
    if width * height >= 100 * parts:
        # Near-equal shares: each within a couple of rows/columns of 1/parts.
        assert max(areas) <= 1.05 * width * height / parts + 2 * max(shape)


def test_bounding_of_strided_data() -> None:
    # Fortran-ordered pixels (channel stride != 4 bytes) take the copying path.
    frame = np.zeros((*SHAPE, 4), np.float32)
    frame[2:4, 6:9] = 0.5
    image = SparseImage.from_full(np.asfortranarray(frame))
    assert image.bounding().rect == (6, 2, 3, 2)

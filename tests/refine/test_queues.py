import numpy as np

from gr_jax.refine.queues import SnippetQueues


class Item:
    def __init__(self, index, x, yaw=0.0):
        self.index = index
        self.T_wc = np.eye(4)
        c, s = np.cos(yaw), np.sin(yaw)
        self.T_wc[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
        self.T_wc[0, 3] = x


def test_keyframes_gated_by_translation_not_rotation():
    q = SnippetQueues()
    assert q.offer_keyframe(Item(0, 0.0))
    assert not q.offer_keyframe(Item(1, 0.0))  # static
    assert not q.offer_keyframe(Item(2, 0.0, yaw=0.5))  # pure rotation
    assert not q.offer_keyframe(Item(3, 0.04))
    assert q.offer_keyframe(Item(4, 0.06))
    assert [k.index for k in q.keyframes] == [0, 4]


def test_keyframe_snippet_offsets_over_full_queue():
    q = SnippetQueues()
    for i in range(15):
        q.offer_keyframe(Item(i, 0.1 * i))
    assert len(q.keyframes) == 11  # bounded
    s = q.keyframe_snippet((-9, -6, -3, 1))
    assert s.target.index == 13
    assert [k.index for k in s.sources] == [4, 7, 10, 14]


def test_keyframe_snippet_partial_queue_uses_existing_offsets():
    q = SnippetQueues()
    assert q.keyframe_snippet() is None
    q.offer_keyframe(Item(0, 0.0))
    assert q.keyframe_snippet() is None  # needs i+1
    for i in range(1, 5):
        q.offer_keyframe(Item(i, 0.1 * i))
    s = q.keyframe_snippet()
    assert s.target.index == 3 and [k.index for k in s.sources] == [0, 4]


def test_frame_snippet_three_keyframes_and_previous_frame():
    q = SnippetQueues()
    for i in range(6):
        q.offer_keyframe(Item(i, 0.1 * i))
    assert q.frame_snippet() is None
    assert q.offer_frame(Item(10, 0.52))
    assert not q.offer_frame(Item(11, 0.525))  # moved 5 mm < 1 cm
    assert q.offer_frame(Item(12, 0.54))
    s = q.frame_snippet(3)
    assert s.target.index == 12
    assert [k.index for k in s.sources] == [3, 4, 5, 10]
    q.clear()
    assert not q.keyframes and not q.frames

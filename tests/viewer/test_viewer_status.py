"""What the viewer reads of a tick (issue 26.3): the controller's Status as fields, a stored
sequence's PlaybackStatus told apart by its type, and the 4D Video Textures in the weights the
controller computed (not computed again). No browser needed."""

import dataclasses

import numpy as np
import pytest

from surfanim.parametric.controller import Controller


class _Capture:
    """A stand-in capture: every frame captured, every vertex seen (what source_views reads)."""

    def __init__(self, n_frames: int, n_vertices: int):
        self.frames = np.arange(n_frames)
        self.visibility = np.ones((n_frames, 1, n_vertices), bool)

    def frame_index(self, frame: int) -> int:
        return int(np.clip(frame, 0, len(self.frames) - 1))


def _walking(parametric_graph, seconds: float = 3.0):
    c = Controller(*parametric_graph)
    c.command({"speed": 1.6})  # between walk and jog: a blend of two sources
    status = None
    for _ in range(int(seconds * c.fps)):
        _, status = c.tick(1 / c.fps)
    assert status is not None and status.node == "locomotion" and (status.weights > 0).sum() == 2
    return status


def test_the_4dvt_sources_are_in_the_controllers_weights(parametric_graph, parametric_studio):
    from surfanim.viewer.video_texture import PageTextures

    graph, _ = parametric_graph
    status = _walking(parametric_graph)
    captures = {n: _Capture(s.n_frames, s.vertices.shape[1]) for n, s in parametric_studio.items()}
    textures = PageTextures(graph, captures, parametric_studio, parametric_studio["stand"].faces)
    views = textures.sources(status)
    shown = status.weights[status.weights > 0]
    assert [v.weight for v in views] == pytest.approx(shown) and sum(v.weight for v in views) == pytest.approx(1)
    # The weights carried are the ones used: a Status with others gives those others.
    other = np.zeros_like(status.weights)
    other[-1] = 1.0
    (only,) = textures.sources(dataclasses.replace(status, weights=other))
    assert only.weight == 1.0 and only.capture is captures[status.sources[-1]]


def test_the_page_status_reads_fields_and_tells_playback_by_type(parametric_graph):
    from surfanim.viewer.server import PlaybackStatus, status_markdown

    status = _walking(parametric_graph)
    text = status_markdown(status, 24.96)
    shown = [f"{n} {w:.2f}" for n, w in zip(status.sources, status.weights, strict=True) if w > 0]
    assert text == (
        f"**space** locomotion  \n**weights** {', '.join(shown)}  \n"
        f"**updates** 25.0/s, tick {status.tick_ms:.2f} ms  \n"
    )
    played = status_markdown(PlaybackStatus("walk (runs/db)", 12), 25.0)
    assert played == "**space** playback walk \\(runs/db\\)  \n**weights** -  \n**updates** 25.0/s, tick 0.00 ms  \n"

"""Replay of retargeted ShadowHand sequences: videos, and physics replays on real objects."""

from robots.replay.physics_replay import PhysicsReplayReport, physics_replay
from robots.replay.video import render_retargeted, write_video

__all__ = ["PhysicsReplayReport", "physics_replay", "render_retargeted", "write_video"]

"""Rerun recordings (``.rrd``) of evaluation episodes: written by the shared episode runner, opened by
``aco-bench replay``. See :mod:`aco_bench.replay.record` for what one recording holds."""

from aco_bench.replay.record import (RECORD_POLICIES, RERUN_VERSION, EpisodeRecorder, episode_file,
                                     record_policy_from_env, set_record_policy, write_episode)

__all__ = ["RECORD_POLICIES", "RERUN_VERSION", "EpisodeRecorder", "episode_file", "record_policy_from_env",
           "set_record_policy", "write_episode"]

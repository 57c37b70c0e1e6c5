"""The noisy PID expert: settings (``expert/*.yaml``), the clean controller, the noise wrapper."""

from aco_bench.expert.noise import ExpertAction, NoisyExpert
from aco_bench.expert.pid import PIDExpert
from aco_bench.expert.settings import ExpertSettings, load_expert_settings

__all__ = ["ExpertAction", "ExpertSettings", "NoisyExpert", "PIDExpert", "load_expert_settings"]

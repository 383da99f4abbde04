"""The HAOI manipulation language model of SynHLMA and the token-model policy.

* :class:`LMConfig` (backbone, prompts, sequence rule, objective; saved as ``lm_config.json``);
* :class:`ManipulationLM` (``forward(cond, ids, ...) -> (LMOutput, LMLoss)``; the small
  backbone) and the Hugging Face backbone with LoRA (:mod:`policies.lm.hf_backbone`);
* :func:`generate` (grammar-constrained, batched, seeded, key-value cache), with decoding rules
  on top (:mod:`policies.lm.constraint`: the named side, :mod:`policies.lm.side_constraint`;
  the stated amount, :mod:`policies.lm.amount_constraint`);
* :func:`train_lm` with :class:`LMTrainConfig` (``haoi train lm``);
* :class:`TokenPolicy` (``load(run)``, ``propose(instruction, obj, task, context, n, seed)``,
  ``run_episode(env)``) and :func:`physics_check`.
"""

from policies.lm.config import TASKS, LMConfig
from policies.lm.errors import LMCheckpointError, LMError, LMInputError
from policies.lm.generate import SamplingConfig, generate
from policies.lm.model import Conditioning, LMLoss, LMOutput, ManipulationLM
from policies.lm.physics_check import PhysicsCheck, physics_check
from policies.lm.policy import GeneratedSequence, TokenPolicy, load_sequence
from policies.lm.trainer import LMTrainConfig, LMTrainResult, train_lm
from policies.lm.vocab import SPECIAL_TOKENS, Vocabulary

__all__ = [
    "SPECIAL_TOKENS",
    "TASKS",
    "Conditioning",
    "GeneratedSequence",
    "LMCheckpointError",
    "LMConfig",
    "LMError",
    "LMInputError",
    "LMLoss",
    "LMOutput",
    "LMTrainConfig",
    "LMTrainResult",
    "ManipulationLM",
    "PhysicsCheck",
    "SamplingConfig",
    "TokenPolicy",
    "Vocabulary",
    "generate",
    "load_sequence",
    "physics_check",
    "train_lm",
]

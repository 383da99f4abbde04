"""The Hugging Face backbone: any causal LM in a local directory, with LoRA (peft).

The model's vocabulary is extended by the manipulation vocabulary (:mod:`policies.lm.vocab`):
the special tokens and the codebook ranges are appended after its text ids
(``resize_token_embeddings``). The prefix (object, joint, facts, and the instruction's per-token
sentence-encoder states) is projected into the model's embedding space by linear projections, as
the paper's "linear projection and embedding layer"; the instruction does not go through the
model's own text tokenizer, so a model directory needs no tokenizer files.

Training follows the paper's two stages (``LMTrainConfig.stage``):

1. ``align``: the backbone is frozen; only the new token embeddings (the rows of
   ``embed_tokens`` and ``lm_head`` past the text vocabulary) and the projections learn;
2. ``instruct``: LoRA adapters (rank 16, alpha 32, dropout 0.05 on q_proj, v_proj,
   embed_tokens, lm_head) learn; the stage-1 embeddings and projections are frozen.

Vicuna-7B v1.5 on a GPU, the paper's settings (micro batch 6, accumulation to 128 is the
``batch_size`` of the global batch, lr 3e-4, prompts of at most 256 ids)::

    haoi train lm --data DIR --tokenizer TOKRUN --out RUN --backbone hf \\
        --model-dir /models/vicuna-7b-v1.5 --stage align --steps 2000 --lr 3e-4 --device cuda
    haoi train lm ... --stage instruct --steps 20000 --lr 3e-4 --device cuda
"""

from __future__ import annotations

import inspect
from dataclasses import replace

import torch
from torch import nn

from policies.lm.config import LMConfig
from policies.lm.errors import LMError, LMInputError
from policies.lm.model import ManipulationLM

PROJECTIONS = (
    "point_net",
    "object_proj",
    "joint_proj",
    "facts_proj",
    "text_proj",
    "segment",
    "prefix_pos",
    "col_emb",
    "frame_emb",
)
"""The modules stage 1 trains besides the new token rows."""


def _load_causal_lm(model_dir: str):
    if not model_dir:
        raise LMInputError(
            "hf_model_dir",
            "the hf backbone needs --model-dir (a local Hugging Face model directory)",
        )
    from transformers import AutoModelForCausalLM

    try:
        return AutoModelForCausalLM.from_pretrained(model_dir, local_files_only=True)
    except (OSError, ValueError) as e:
        raise LMInputError(
            "hf_model_dir", f"{model_dir!r} is not a loadable causal LM ({e})"
        ) from None


class HFManipulationLM(ManipulationLM):
    """A Hugging Face causal LM speaking the manipulation vocabulary.

    Args:
        config: the configuration (``backbone="hf"``, ``hf_model_dir``).
        stage: ``"align"``, ``"instruct"`` or ``"full"`` (everything that is not frozen by the
            stages learns).
        model: an already built ``PreTrainedModel`` (tests build a tiny one in memory); default:
            loaded from ``config.hf_model_dir``.
    """

    def __init__(self, config: LMConfig, stage: str = "align", model=None):
        hf = model if model is not None else _load_causal_lm(config.hf_model_dir)
        hidden = int(hf.config.hidden_size)
        super().__init__(replace(config, d_model=hidden, num_heads=1), own_backbone=False)
        self.saved = config
        self.text_vocab = int(hf.get_input_embeddings().weight.shape[0])
        hf.resize_token_embeddings(self.text_vocab + self.vocab.size)
        self.hf = hf
        self.stage = "align"
        self.to_stage(stage)

    def to_stage(self, stage: str) -> None:
        """Moves to a training stage: ``instruct`` (and ``full``) wrap the backbone in LoRA
        adapters (once), then the stage's parameters are the trainable ones."""
        if stage in ("instruct", "full") and not hasattr(self.hf, "get_base_model"):
            try:
                from peft import LoraConfig, get_peft_model
            except ImportError:
                raise LMError("the hf backbone's LoRA needs peft: pip install peft") from None
            c = self.saved
            lora = LoraConfig(
                r=c.lora_rank,
                lora_alpha=c.lora_alpha,
                lora_dropout=c.lora_dropout,
                target_modules=list(c.lora_targets),
            )
            self.hf = get_peft_model(self.hf, lora)
        self.stage = stage
        self._freeze(stage)

    def _freeze(self, stage: str) -> None:
        base = self.hf.get_base_model() if hasattr(self.hf, "get_base_model") else self.hf
        for p in self.hf.parameters():
            p.requires_grad_(False)
        emb, head = base.get_input_embeddings(), base.get_output_embeddings()
        for hook in getattr(self, "_row_hooks", []):
            hook.remove()
        self._row_hooks = []
        if stage == "align":
            for w in {id(emb.weight): emb.weight, id(head.weight): head.weight}.values():
                w.requires_grad_(True)
                keep = torch.zeros(w.shape[0], 1, dtype=w.dtype)
                keep[self.text_vocab :] = 1.0
                self._row_hooks.append(w.register_hook(lambda g, k=keep: g * k.to(g.device)))
        else:
            for name, p in self.hf.named_parameters():
                if "lora_" in name:
                    p.requires_grad_(True)
            for name in PROJECTIONS:
                for p in getattr(self, name).parameters():
                    p.requires_grad_(stage == "full")

    def embed_ids(self, ids: torch.Tensor, frames: torch.Tensor, start: int) -> torch.Tensor:
        emb = self.hf.get_input_embeddings()
        return emb(ids + self.text_vocab) + self.id_extras(ids, frames)

    def _run(self, x, key_valid, past: int = 0, cache=None):
        base = self.hf.get_base_model() if hasattr(self.hf, "get_base_model") else self.hf
        # transformers 5 names the key-value cache ``cache``; 4.x named it ``past_key_values``.
        name = (
            "cache" if "cache" in inspect.signature(base.forward).parameters else "past_key_values"
        )
        out = self.hf(
            inputs_embeds=x,
            attention_mask=key_valid.long(),
            use_cache=True,
            output_hidden_states=True,
            **{name: cache},
        )
        return out.hidden_states[-1], getattr(out, name)

    def logits(self, h: torch.Tensor) -> torch.Tensor:
        head = self.hf.get_output_embeddings()
        return head(h)[..., self.text_vocab :]


def tiny_llama(
    vocab_size: int = 64, hidden: int = 32, layers: int = 2, heads: int = 2
) -> nn.Module:
    """A randomly initialised tiny Llama built in memory (tests and the per-step cost note)."""
    from transformers import LlamaConfig, LlamaForCausalLM

    cfg = LlamaConfig(
        vocab_size=vocab_size,
        hidden_size=hidden,
        intermediate_size=2 * hidden,
        num_hidden_layers=layers,
        num_attention_heads=heads,
        num_key_value_heads=heads,
        max_position_embeddings=512,
    )
    return LlamaForCausalLM(cfg)

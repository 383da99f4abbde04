"""Where the shipped default models live, what they are, and whether they are intact.

Layout of the models folder (``policies/defaults/models/`` inside the package)::

    manifest.json            every file's SHA-256 and size, the held-out numbers, the recipe
    recipe.json              the commands (data build, training, packing) that made the models
    MODEL_CARD.md            what each model is, how it was made and how it scores
    lm/                      a ``haoi train lm`` run: latest.json, checkpoints/, tokenizer/
    imitation/<category>/    a ``haoi imitate`` policy: policy.safetensors + policy.json
    sample/sequences.npz     the held-out sample the recorded numbers are measured on
    sample/episodes.jsonl    held-out imitation episodes (episode specs, one JSON a line)

Everything is JSON and safetensors: loading runs no code. ``haoi models verify`` checks the
checksums and reproduces the recorded numbers.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from haoi_envs.constants import CATEGORIES
from haoi_envs.errors import HaoiError, check_choice

MODELS_DIR = Path(__file__).resolve().parent / "models"
"""The package's models folder."""
MANIFEST_FILE = "manifest.json"
RECIPE_FILE = "recipe.json"
CARD_FILE = "MODEL_CARD.md"
LM_DIR = "lm"
IMITATION_DIR = "imitation"
SAMPLE_DIR = "sample"
SAMPLE_SEQUENCES = "sequences.npz"
SAMPLE_EPISODES = "episodes.jsonl"
FORMAT = "haoi-default-models"
FORMAT_VERSION = 1
SIZE_LIMIT_BYTES = 40 * 1024 * 1024
"""The most the shipped models may weigh together (40 MiB)."""


class ShippedModelError(HaoiError):
    """Shipped models that are missing, damaged, or of another format."""


def models_dir(root: str | os.PathLike | None = None) -> Path:
    """The models folder (``root``, or the package's)."""
    return MODELS_DIR if root is None else Path(root)


def read_manifest(root: str | os.PathLike | None = None) -> dict:
    """The manifest of a models folder.

    Raises:
        ShippedModelError: no manifest, or one of another format.
    """
    path = models_dir(root) / MANIFEST_FILE
    if not path.is_file():
        raise ShippedModelError(
            f"no shipped models in {os.fspath(path.parent)!r} (no {MANIFEST_FILE}); make them "
            f"with the commands of {RECIPE_FILE} and `haoi models pack`"
        )
    m = json.loads(path.read_text())
    if m.get("format") != FORMAT or m.get("format_version") != FORMAT_VERSION:
        raise ShippedModelError(
            f"{os.fspath(path)!r} is not a haoi default-models manifest of version "
            f"{FORMAT_VERSION} (format {m.get('format')!r}, version {m.get('format_version')!r})"
        )
    return m


def lm_run(root: str | os.PathLike | None = None) -> Path:
    """The shipped language-model run (with its tokenizer), for ``TokenPolicy.load``."""
    read_manifest(root)
    return models_dir(root) / LM_DIR


def imitation_categories(root: str | os.PathLike | None = None) -> list[str]:
    """Categories with a shipped imitation policy."""
    return list(read_manifest(root).get("imitation", {}))


def imitation_run(category: str, root: str | os.PathLike | None = None) -> Path | None:
    """The shipped imitation policy of a category (``None`` where none ships).

    Raises:
        InvalidChoiceError: an unknown category.
    """
    check_choice("category", category, CATEGORIES)
    if category not in imitation_categories(root):
        return None
    return models_dir(root) / IMITATION_DIR / category


def sample_path(name: str, root: str | os.PathLike | None = None) -> Path:
    """A file of the held-out sample."""
    return models_dir(root) / SAMPLE_DIR / name


def model_files(root: str | os.PathLike | None = None) -> list[Path]:
    """Every file of a models folder but the manifest, sorted."""
    base = models_dir(root)
    return sorted(
        p
        for p in base.rglob("*")
        if p.is_file() and p.name != MANIFEST_FILE and "__pycache__" not in p.parts
    )


def check_files(root: str | os.PathLike | None = None) -> list[str]:
    """Files that differ from the manifest (missing, extra, or with another SHA-256).

    Returns:
        One line per problem (empty: every file matches its recorded checksum).
    """
    from policies.checkpoints import sha256_of

    base = models_dir(root)
    recorded = read_manifest(root)["files"]
    problems = []
    present = {p.relative_to(base).as_posix(): p for p in model_files(root)}
    for rel, info in sorted(recorded.items()):
        p = present.pop(rel, None)
        if p is None:
            problems.append(f"{rel}: missing")
        elif sha256_of(p) != info["sha256"]:
            problems.append(
                f"{rel}: SHA-256 {sha256_of(p)[:12]}..., recorded {info['sha256'][:12]}..."
            )
    problems.extend(f"{rel}: not in the manifest" for rel in sorted(present))
    return problems


def total_bytes(root: str | os.PathLike | None = None) -> int:
    """Bytes of every model file (what the size limit counts)."""
    return sum(p.stat().st_size for p in model_files(root))

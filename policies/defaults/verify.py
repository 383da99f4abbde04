"""Checking the shipped models: checksums, size, and the recorded held-out numbers."""

from __future__ import annotations

import os
from dataclasses import dataclass

from policies.defaults import sample as smp
from policies.defaults import store


@dataclass(frozen=True)
class VerifyReport:
    """What ``haoi models verify`` found.

    Attributes:
        file_problems: files missing, extra, or with another SHA-256 than recorded.
        bytes: size of the model files.
        measured: the sample's numbers measured now (``None`` when not measured).
        number_problems: numbers outside their tolerance of the recorded ones.
    """

    file_problems: list[str]
    bytes: int
    measured: dict | None
    number_problems: list[str]

    @property
    def ok(self) -> bool:
        """No problem and within the size limit."""
        return (
            not self.file_problems
            and not self.number_problems
            and self.bytes <= store.SIZE_LIMIT_BYTES
        )


def _measure(root: str | os.PathLike | None, categories: list[str]) -> dict:
    """The sample's numbers measured now with the models of ``root`` (those categories'
    imitation policies)."""
    from policies.defaults import default_imitation_policy, default_token_policy

    records = smp.load_records(store.sample_path(store.SAMPLE_SEQUENCES, root))
    specs = smp.episodes_by_category(
        smp.load_episodes(store.sample_path(store.SAMPLE_EPISODES, root))
    )
    pols = {c: default_imitation_policy(c, root) for c in categories}
    return smp.measure(default_token_policy(root=root), pols, records, specs)


def verify(
    root: str | os.PathLike | None = None,
    numbers: bool = True,
    categories: list[str] | None = None,
) -> VerifyReport:
    """Checks a models folder (default: the package's).

    Args:
        root: the models folder.
        numbers: also reproduce the sample's recorded numbers (about a minute).
        categories: imitation policies to run (default: every shipped one).

    Raises:
        ShippedModelError: no manifest.
    """
    manifest = store.read_manifest(root)
    problems = store.check_files(root)
    size = store.total_bytes(root)
    measured, bad = None, []
    if numbers and not problems:
        cats = categories if categories is not None else store.imitation_categories(root)
        measured = _measure(root, cats)
        recorded = dict(manifest["sample"]["packed"])
        recorded["policy_success"] = {
            c: v for c, v in recorded["policy_success"].items() if c in cats
        }
        bad = smp.compare(recorded, measured)
    return VerifyReport(problems, size, measured, bad)


def record_numbers(
    root: str | os.PathLike | None = None,
    reason: str = "",
    categories: list[str] | None = None,
) -> dict:
    """Re-measures the sample's numbers and records them as the packed models' numbers.

    For when the code that turns the models into numbers changes (the decoding rules, the
    physics check), not the models: the files must match their checksums. The manifest's
    ``sample.packed`` numbers are replaced by the measured ones, with the commit and the reason
    (``sample.recorded``), and the model card is rewritten; both files are written atomically.
    The numbers of the original (unpacked) runs stay as they were measured at packing.

    Args:
        root: the models folder (default: the package's).
        reason: why the numbers moved (kept in the manifest and the card).
        categories: imitation policies to re-measure (default: every shipped one); the others
            keep their recorded numbers.

    Returns:
        The new manifest.

    Raises:
        ShippedModelError: no manifest, or files that fail their checksums.
    """
    import time

    from policies.defaults.pack import commit_id, write_card_and_manifest

    manifest = store.read_manifest(root)
    problems = store.check_files(root)
    if problems:
        raise store.ShippedModelError(
            "the models' files do not match their manifest, so their numbers are not "
            "re-recorded: " + "; ".join(problems)
        )
    folder = store.models_dir(root)
    cats = categories if categories is not None else store.imitation_categories(root)
    measured = _measure(root, cats)
    sample = manifest["sample"]
    kept = dict(sample["packed"]["policy_success"])
    kept.update(measured["policy_success"])
    sample["packed"] = {**measured, "policy_success": kept}
    sample["recorded"] = {
        "commit": commit_id(),
        "at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "reason": reason,
        "categories": sorted(cats),
    }
    write_card_and_manifest(folder, manifest)
    return manifest

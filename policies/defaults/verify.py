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
    from policies.defaults import default_imitation_policy, default_token_policy

    manifest = store.read_manifest(root)
    problems = store.check_files(root)
    size = store.total_bytes(root)
    measured, bad = None, []
    if numbers and not problems:
        records = smp.load_records(store.sample_path(store.SAMPLE_SEQUENCES, root))
        specs = smp.episodes_by_category(
            smp.load_episodes(store.sample_path(store.SAMPLE_EPISODES, root))
        )
        cats = categories if categories is not None else store.imitation_categories(root)
        pols = {c: default_imitation_policy(c, root) for c in cats}
        measured = smp.measure(default_token_policy(root=root), pols, records, specs)
        recorded = dict(manifest["sample"]["packed"])
        recorded["policy_success"] = {
            c: v for c, v in recorded["policy_success"].items() if c in cats
        }
        bad = smp.compare(recorded, measured)
    return VerifyReport(problems, size, measured, bad)

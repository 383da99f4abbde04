"""Errors of the HAOI-Lang dataset: bad records, damaged shards, version and build mismatches."""

from __future__ import annotations

import os

from haoi_envs.errors import HaoiError, InvalidArgumentError


class DatasetError(HaoiError):
    """A HAOI-Lang dataset directory that cannot be used as it is."""


class InvalidRecordError(InvalidArgumentError):
    """A sequence record with a missing key, a wrong shape or dtype, or non-finite values.

    Args:
        key: the dataset key that was wrong, e.g. ``"hand_pose"``.
        message: what was wrong (expected and got).
    """

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(f"sequence record key {key!r}: {message}")


class CorruptShardError(DatasetError):
    """A shard whose checksum does not match the manifest, or that cannot be read.

    Args:
        path: the shard file.
        reason: what was wrong with it.
    """

    def __init__(self, path: str | os.PathLike, reason: str):
        self.path = os.fspath(path)
        self.reason = reason
        super().__init__(
            f"damaged shard {self.path!r}: {reason}; delete it and run 'haoi data build' with the "
            "same arguments again to rebuild it"
        )


class SchemaVersionError(DatasetError):
    """A dataset written with a schema version this code does not read.

    Args:
        path: the manifest or shard.
        found: the version stored there.
        expected: the version this code reads.
    """

    def __init__(self, path: str | os.PathLike, found: object, expected: object):
        self.path, self.found, self.expected = os.fspath(path), found, expected
        super().__init__(
            f"{self.path!r} has HAOI-Lang schema version {found!r}, but this haoi reads version "
            f"{expected!r}; rebuild the dataset with 'haoi data build' or install the haoi "
            "version that wrote it"
        )


class BuildMismatchError(DatasetError):
    """An output directory that already holds a build made with different arguments."""


class OptionalDependencyError(HaoiError, ImportError):
    """A feature that needs an optional package that is not installed.

    Args:
        package: the missing package, e.g. ``"ray"``.
        feature: what needed it.
        extra: the ``pip install`` extra that provides it.
    """

    def __init__(self, package: str, feature: str, extra: str):
        self.package = package
        super().__init__(
            f"{feature} needs the optional package {package!r}, which is not installed; install "
            f"it with: pip install 'haoi[{extra}]' (or choose another option)"
        )

"""Campaign storage: the directory layout, atomic writes, trial files and their manifests.

Layout of a campaign directory ``DIR``::

    DIR/campaign.json                        what was asked (scenario, controllers, seeds, parameters)
    DIR/trials/<controller>/trial-00007.npz  one trial's arrays (t, x, u, errors, activation, ...)
    DIR/trials/<controller>/trial-00007.json its manifest: campaign key, seed, size and SHA-256 of the .npz
    DIR/summary.json                         the metrics (see :mod:`nspi_sym.campaigns.summary`)
    DIR/report.md, DIR/report.html, DIR/figures/*.png

Nothing lost: each trial is written as soon as it finishes, by the coordinating process, to a
temporary name and renamed into place (``os.replace``): first the ``.npz``, then its manifest
holding the ``.npz``'s SHA-256. A trial counts as done only when its manifest parses, belongs to
this campaign (same scenario, parameters and seed) and the ``.npz`` has the recorded size and
checksum, so a half-written, truncated or corrupted trial is detected and recomputed, never used.
Every file is listed in the campaign's file list before it is written, and each manifest also
holds the campaign's spec and identity, so a damaged campaign.json can be rebuilt (:mod:`.record`).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import uuid
import warnings
from pathlib import Path

import numpy as np

from ..errors import CampaignError, ConfigError
from .parameter_names import canonical
from .record import CAMPAIGN_FILE, FileList, damaged_record_error, parse_record, rebuild_record
from .spec import CampaignSpec, trial_seed

SUMMARY_FILE = "summary.json"
LOCK_FILE = ".nspi-lock"


def atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


class TrialStore:
    """The trial files of a campaign directory (see the module docstring)."""

    def __init__(self, root, files: FileList | None = None):
        self.root = Path(root)
        self.files = files if files is not None else FileList(self.root)

    def trial_dir(self, controller: str) -> Path:
        return self.root / "trials" / controller

    def npz_path(self, controller: str, index: int) -> Path:
        return self.trial_dir(controller) / f"trial-{index:05d}.npz"

    def manifest_path(self, controller: str, index: int) -> Path:
        return self.trial_dir(controller) / f"trial-{index:05d}.json"

    def write(self, spec: CampaignSpec, result: dict, identity: dict | None = None) -> None:
        """Store one finished trial: the .npz, then its manifest with the checksum, the seed the
        trial ran with (``result["trial_seed"]``) and the campaign's spec and ``identity``."""
        c, i = result["controller"], result["index"]
        directory = self.trial_dir(c)
        self.files.add(self.npz_path(c, i), self.manifest_path(c, i))
        directory.mkdir(parents=True, exist_ok=True)
        meta = {
            "key": spec.key,
            "scenario": spec.scenario,
            "controller": c,
            "index": i,
            "trial_seed": result["trial_seed"],
        }
        buf = io.BytesIO()
        np.savez_compressed(buf, meta=np.asarray(json.dumps(meta)), **result["arrays"])
        data = buf.getvalue()
        atomic_write(self.npz_path(c, i), data)
        manifest = dict(
            meta,
            file=self.npz_path(c, i).name,
            bytes=len(data),
            sha256=hashlib.sha256(data).hexdigest(),
            worker=result.get("worker", {}),
            campaign=spec.to_json(),
            identity=identity,
        )
        atomic_write(self.manifest_path(c, i), (json.dumps(manifest, indent=1) + "\n").encode())

    def check(self, spec: CampaignSpec, controller: str, index: int) -> str | None:
        """``None`` if the trial is stored intact for this campaign, else why it must be computed."""
        npz, man = self.npz_path(controller, index), self.manifest_path(controller, index)
        if not man.exists():
            return "missing" if not npz.exists() else "half-written (data file without manifest)"
        try:
            manifest = json.loads(man.read_text(encoding="utf-8"))
            expected = (spec.key, controller, index, trial_seed(spec.seed, index))
            found = (manifest["key"], manifest["controller"], manifest["index"], manifest["trial_seed"])
            size, digest = int(manifest["bytes"]), str(manifest["sha256"])
        except (OSError, ValueError, KeyError, TypeError):
            return "unreadable manifest"
        if found != expected:
            return "belongs to a different campaign"
        if not npz.exists():
            return "data file missing"
        data = npz.read_bytes()
        if len(data) != size:
            return f"truncated or altered data file ({len(data)} bytes, manifest says {size})"
        if hashlib.sha256(data).hexdigest() != digest:
            return "corrupted data file (SHA-256 mismatch)"
        return None

    def load(self, spec: CampaignSpec, controller: str, index: int) -> dict:
        """The arrays of a stored trial, verified; :class:`CampaignError` if it is not intact."""
        why = self.check(spec, controller, index)
        if why is not None:
            raise CampaignError(
                f"trial {index} of {controller!r} in {self.root}: {why}; run again with --resume to recompute it"
            )
        with np.load(self.npz_path(controller, index), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files if k != "meta"}
        return arrays

    def seed(self, controller: str, index: int) -> int:
        """The seed a stored trial ran with, as its manifest records it."""
        return int(json.loads(self.manifest_path(controller, index).read_text(encoding="utf-8"))["trial_seed"])

    def clean_temporaries(self) -> int:
        """Delete temporary files left by a killed writer; returns how many."""
        n = 0
        base = self.root / "trials"
        if base.is_dir():
            for path in base.glob("*/.*.tmp-*"):
                with contextlib.suppress(OSError):
                    path.unlink()
                    n += 1
        for path in self.root.glob(".*.tmp-*"):
            with contextlib.suppress(OSError):
                path.unlink()
                n += 1
        return n


@contextlib.contextmanager
def directory_lock(root: Path):
    """Exclusive lock on a campaign directory, so two processes never write one at once."""
    import fcntl

    root.mkdir(parents=True, exist_ok=True)
    fh = open(root / LOCK_FILE, "a+")
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise ConfigError(
                f"{root} is in use by another nspi process; wait for it or choose another --out"
            ) from None
        yield
    finally:
        fh.close()


def read_record(root: Path) -> dict | None:
    """The campaign record of ``root``: campaign.json, or, if that is damaged or missing while
    trials are stored, the record rebuilt from the trial manifests (with a warning). None if
    ``root`` holds no campaign; :class:`ConfigError` if the record is damaged beyond repair."""
    root = Path(root)
    record, why = parse_record(root)
    if record is not None:
        return record
    if why == "missing" and not (root / "trials").is_dir():
        return None
    rebuilt, how = rebuild_record(root)
    if rebuilt is None:
        if why == "missing":
            return None
        raise damaged_record_error(root, why, how)
    warnings.warn(f"nspi_sym: {root / CAMPAIGN_FILE} is {why}; {how}", RuntimeWarning, stacklevel=2)
    return rebuilt


def load_campaign(root) -> tuple[CampaignSpec, dict]:
    """The spec and the campaign.json record of an existing campaign directory."""
    root = Path(root)
    old = read_record(root) if root.is_dir() else None
    if old is None:
        raise ConfigError(
            f"{root} holds no campaign ({CAMPAIGN_FILE} is missing); give the --out of an nspi run or compare"
        )
    spec = CampaignSpec(
        old["kind"],
        old["scenario"],
        list(old["controllers"]),
        int(old["trials"]),
        int(old["seed"]),
        dict(old.get("overrides") or {}),
        canonical(old.get("values"), warn=False),
        old.get("key", ""),
    )
    return spec, old

"""scripts/clean_shm.py removes the shared-memory files of dead Fast DDS participants, never a live one's."""

import fcntl
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _module():
    spec = importlib.util.spec_from_file_location("clean_shm", ROOT / "scripts" / "clean_shm.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_only_files_whose_lock_nobody_holds_are_removed(tmp_path):
    dead, live = "fastrtps_0123456789abcdef", "fastrtps_fedcba9876543210"
    for name in (dead, dead + "_el", live, live + "_el", "fastrtps_port7011", "fastrtps_port7011_el",
                 "sem.fastrtps_port7011_mutex", "fastrtps_port7012", "fastrtps_port7012_sl", "fastrtps_port7013",
                 "sem.mp-abc", "other_el"):
        (tmp_path / name).write_bytes(b"x")
    held = [open(tmp_path / (live + "_el"), "ab"), open(tmp_path / "fastrtps_port7012_sl", "ab")]
    try:
        for f in held:  # as a running participant holds them
            fcntl.flock(f, fcntl.LOCK_EX)
        got = _module().clean(tmp_path)
    finally:
        for f in held:
            f.close()
    assert got == {"segments": 1, "ports": 1, "in_use": 2}
    left = sorted(p.name for p in tmp_path.iterdir())
    # the live segment and port stay; a port file without a lock file and foreign files are not ours to judge
    assert left == sorted([live, live + "_el", "fastrtps_port7012", "fastrtps_port7012_sl", "fastrtps_port7013",
                           "other_el", "sem.mp-abc"])


def test_a_missing_folder_is_nothing_to_clean(tmp_path):
    assert _module().clean(tmp_path / "none") == {"segments": 0, "ports": 0, "in_use": 0}

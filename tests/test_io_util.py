"""seamcrafter.io_util: outputs written atomically where they are files, written through where
they are not (devices, FIFOs, standard output), temp files of killed runs cleaned, claims."""

import os
import signal
import stat
import subprocess
import sys
import threading
import time

import pytest

from seamcrafter.errors import OutputError
from seamcrafter.io_util import (
    STALE_TEMP_S,
    atomic_open,
    atomic_write_all,
    atomic_write_bytes,
    atomic_write_text,
    ensure_writable,
    release_claim,
    remove_stale_temps,
    try_claim,
)


def char_device(path, minor):
    """A character device node like /dev/null (minor 3) or /dev/full (minor 7), made in the
    test's own folder: the real ones must not be put at risk by a test of code that could
    replace them."""
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, minor))
    except (PermissionError, OSError) as exc:
        pytest.skip(f"can't make a device node here ({exc})")
    return path


def parts(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".part"))


def dead_pid():
    """The pid of a process that has ended (and been reaped)."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


# ----------------------------------------------------------------------------------------------
# targets that are not regular files
# ----------------------------------------------------------------------------------------------


def test_a_symlink_is_kept_and_the_file_it_points_at_replaced(tmp_path):
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "scores.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(os.path.relpath(target, tmp_path))  # relative: resolved from the link's folder
    atomic_write_text(link, "new")
    assert link.is_symlink() and os.readlink(link) == os.path.relpath(target, tmp_path)
    assert target.read_text() == "new"
    assert parts(tmp_path) == [] and parts(tmp_path / "real") == []


def test_a_dangling_symlink_gets_its_target_made(tmp_path):
    link = tmp_path / "link.json"
    link.symlink_to(tmp_path / "made.json")
    atomic_write_text(link, "x")
    assert link.is_symlink() and (tmp_path / "made.json").read_text() == "x"


def test_a_character_device_is_written_into_not_replaced(tmp_path):
    null = char_device(tmp_path / "null", 3)
    atomic_write_bytes(null, b"some bytes")
    atomic_write_all([(tmp_path / "a.txt", b"a"), (null, b"b")])
    assert stat.S_ISCHR(os.stat(null).st_mode)
    assert (tmp_path / "a.txt").read_bytes() == b"a"
    assert parts(tmp_path) == []


def test_a_full_device_is_an_output_error_and_nothing_else_is_written(tmp_path):
    full = char_device(tmp_path / "full", 7)
    with pytest.raises(OutputError, match="No space left"):
        atomic_write_text(full, "x" * 100)
    assert stat.S_ISCHR(os.stat(full).st_mode)
    # all or nothing: the regular file beside it is not renamed into place either
    with pytest.raises(OutputError, match="No space left"):
        atomic_write_all([(tmp_path / "a.txt", b"a"), (full, b"b" * 100)])
    assert not (tmp_path / "a.txt").exists()
    assert parts(tmp_path) == []


def test_a_fifo_is_written_into_not_replaced(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(open(fifo, "rb").read()))
    reader.start()
    atomic_write_bytes(fifo, b"through the pipe")
    reader.join(10)
    assert got == [b"through the pipe"]
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert parts(tmp_path) == []


def test_dash_is_standard_output(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ensure_writable("-")
    atomic_write_text("-", "to stdout\n")
    assert capsys.readouterr().out == "to stdout\n"
    assert list(tmp_path.iterdir()) == []  # no file named "-"


def test_dev_stdout_is_the_descriptor_not_a_file_put_in_its_place(tmp_path):
    # stdout redirected to a file opened for appending: writing to /dev/stdout must append to
    # it, as a shell's >> asks, not truncate or replace it
    out = tmp_path / "log.txt"
    out.write_text("before\n")
    code = "from seamcrafter.io_util import atomic_write_text; atomic_write_text('/dev/stdout', 'after\\n')"
    with open(out, "a") as fh:
        subprocess.run([sys.executable, "-c", code], stdout=fh, check=True)
    assert out.read_text() == "before\nafter\n"
    assert parts(tmp_path) == []


def test_a_folder_is_refused(tmp_path):
    with pytest.raises(OutputError, match="is a folder"):
        atomic_write_text(tmp_path, "x")


# ----------------------------------------------------------------------------------------------
# temp files of killed runs
# ----------------------------------------------------------------------------------------------


def test_a_temp_file_is_named_after_its_writer(tmp_path):
    with atomic_open(tmp_path / "m.obj", "w") as fh:
        fh.write("v 0 0 0\n")
        (name,) = parts(tmp_path)
    assert name.startswith(f".m.obj.{os.getpid()}@") and name.endswith(".part")
    assert parts(tmp_path) == [] and (tmp_path / "m.obj").read_text() == "v 0 0 0\n"


def test_stale_temps_of_dead_writers_go_and_live_ones_stay(tmp_path):
    from seamcrafter import io_util

    host = io_util._HOST  # as the temp names spell this host
    dead = dead_pid()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        names = {
            f".m.obj.{dead}@{host}.abc123.part": False,  # its run was killed: goes
            f".m.seams.json.{dead}@{host}.x_y.part": False,
            f".m.obj.{live.pid}@{host}.def456.part": True,  # a live run is writing it: stays
            f".m.obj.{os.getpid()}@{host}.ghi789.part": True,  # this process's own
            f".m.obj.{dead}@other-host.jkl012.part": True,  # another host's: can't tell, fresh: stays
            ".m.obj.mno345.part": True,  # an older seamcraft's, fresh: stays
            f".other.obj.{dead}@{host}.pqr678.part": True,  # not an output of this run
        }
        old = {f".m.png.{dead}@other-host.stu901.part", ".m.png.vwx234.part", f".m.png.{live.pid}@{host}.yz5678.part"}
        for n in [*names, *old]:
            (tmp_path / n).write_bytes(b"half a file")
        long_ago = time.time() - STALE_TEMP_S - 60
        for n in old:  # older than any write takes: gone, whoever wrote it
            os.utime(tmp_path / n, (long_ago, long_ago))
        gone = remove_stale_temps([tmp_path / "m.obj", tmp_path / "m.seams.json", tmp_path / "m.png"])
        assert gone == 2 + len(old)
        assert set(parts(tmp_path)) == {n for n, stays in names.items() if stays}
    finally:
        live.kill()
        live.wait()


# ----------------------------------------------------------------------------------------------
# claims
# ----------------------------------------------------------------------------------------------


def test_a_claim_is_exclusive_and_its_file_goes_with_it(tmp_path):
    path = tmp_path / ".m.claim"
    c = try_claim(path)
    assert c is not None
    assert path.read_text().startswith(f"{os.getpid()}@")
    assert try_claim(path) is None  # a second holder (in any process) is refused
    release_claim(c)
    assert not path.exists()
    again = try_claim(path)
    assert again is not None
    release_claim(again)


def test_the_claim_of_a_killed_process_is_free(tmp_path):
    path = tmp_path / ".m.claim"
    code = (f"from seamcrafter.io_util import try_claim\nc = try_claim({str(path)!r})\nassert c\n"
            "print('held', flush=True)\nimport time\ntime.sleep(60)\n")
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert try_claim(path) is None
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert path.exists()  # kill -9: its file stays, its lock does not
    c = try_claim(path)
    assert c is not None
    release_claim(c)

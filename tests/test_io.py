"""Output files (thor_drake.io): whole files by rename for regular files,
direct writes for streams, refusals for other special files, clear errors,
no temporary file left behind; and the output paths of the commands."""

import ast
import errno
import os
import signal
import socket
import stat
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import pytest

from thor_drake import cli
from thor_drake import io as mut
from thor_drake.errors import ThorInputError

REPO = Path(__file__).resolve().parents[1]
STAND = str(REPO / "diagrams" / "stand.yaml")
STAIRS = str(REPO / "diagrams" / "plans" / "fig4_5_stairs.yaml")


def _leftovers(folder):
    return [p.name for p in Path(folder).iterdir()
            if p.name.endswith(".tmp")]


def _mknod(path, kind, device):
    try:
        os.mknod(path, kind | 0o666, device)
    except OSError as e:
        pytest.skip(f"cannot create a device node here: {e}")
    return path


# --- regular files and symbolic links --------------------------------------

def test_new_file_gets_the_umask_mode(tmp_path):
    p = tmp_path / "m.json"
    mut.write_json(p, {"a": 1})
    assert p.read_text() == '{\n  "a": 1\n}\n'
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask
    assert _leftovers(tmp_path) == []


def test_existing_file_keeps_its_mode(tmp_path):
    p = tmp_path / "m.json"
    p.write_text("old")
    p.chmod(0o640)
    mut.write_atomic(p, "new")
    assert p.read_text() == "new"
    assert stat.S_IMODE(p.stat().st_mode) == 0o640


def test_symlink_target_is_replaced_and_the_link_kept(tmp_path):
    target = tmp_path / "data" / "m.json"
    target.parent.mkdir()
    target.write_text("old")
    target.chmod(0o600)
    link = tmp_path / "link.json"
    link.symlink_to(target)
    mut.write_atomic(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text() == "new"
    assert stat.S_IMODE(target.stat().st_mode) == 0o600
    assert _leftovers(tmp_path) == [] and _leftovers(target.parent) == []


def test_dangling_symlink_creates_its_target(tmp_path):
    target = tmp_path / "new.json"
    link = tmp_path / "link.json"
    link.symlink_to(target)
    mut.write_atomic(link, b"bytes")
    assert link.is_symlink() and target.read_bytes() == b"bytes"


# --- streams ---------------------------------------------------------------

def test_fifo_is_written_not_replaced(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    try:
        mut.write_atomic(fifo, "through the pipe")
        assert os.read(reader, 100) == b"through the pipe"
    finally:
        os.close(reader)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert _leftovers(tmp_path) == []


def test_character_device_is_written_not_replaced(tmp_path):
    """A copy of /dev/null (major 1, minor 3) stays a device."""
    dev = _mknod(tmp_path / "null", stat.S_IFCHR, os.makedev(1, 3))
    mut.write_json(dev, {"a": 1})
    assert stat.S_ISCHR(os.stat(dev).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["null"]


def test_dev_null_is_accepted_as_a_stream():
    mut.check_writable("/dev/null")          # stat only; nothing written
    assert mut._kind("/dev/null") == mut._STREAM


def test_dash_is_standard_output(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    mut.write_json("-", {"a": 1})
    assert capsys.readouterr().out == '{\n  "a": 1\n}\n'
    assert list(tmp_path.iterdir()) == []


# --- refused paths and write errors ----------------------------------------

def _socket_path():
    # AF_UNIX paths are limited to ~107 bytes: bind in a short folder.
    folder = Path(tempfile.mkdtemp(prefix="thio"))
    path = folder / "s"
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(path))
    return path, s


@pytest.mark.parametrize("what", ["directory", "socket", "block device"])
def test_other_special_files_are_refused(tmp_path, what):
    if what == "directory":
        path, message = tmp_path, "is a directory"
    elif what == "socket":
        path, sock = _socket_path()
        message = "is a socket"
    else:
        path = _mknod(tmp_path / "blk", stat.S_IFBLK, os.makedev(7, 200))
        message = "is a block device"
    try:
        with pytest.raises(ThorInputError, match=message):
            mut.check_writable(path)
        with pytest.raises(ThorInputError, match=message):
            mut.write_atomic(path, "x")
        assert not stat.S_ISREG(os.stat(path).st_mode)
    finally:
        if what == "socket":
            sock.close()
            path.unlink()
            path.parent.rmdir()


class _FullDisk:
    """A file object whose writes fail as on a full disk."""

    def __init__(self, f):
        self.f = f

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.f.close()

    def write(self, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_full_disk_is_an_input_error_and_keeps_the_old_file(
        tmp_path, monkeypatch):
    p = tmp_path / "m.json"
    p.write_text("old")
    real = os.fdopen
    monkeypatch.setattr(os, "fdopen",
                        lambda fd, *a, **k: _FullDisk(real(fd, *a, **k)))
    with pytest.raises(ThorInputError,
                       match=r"cannot write .*m\.json: No space left"):
        mut.write_atomic(p, "new")
    assert p.read_text() == "old"
    assert _leftovers(tmp_path) == []


def test_permission_denied_at_write_time_is_an_input_error(
        tmp_path, monkeypatch):
    def denied(*a, **k):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))

    monkeypatch.setattr(tempfile, "mkstemp", denied)
    with pytest.raises(ThorInputError, match="cannot write .*: Permission"):
        mut.write_atomic(tmp_path / "m.json", "x")


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="no /proc")
def test_proc_is_an_input_error():
    """/proc takes no new files (even for root, who passes the access
    check): the failure surfaces as an input error."""
    with pytest.raises(ThorInputError, match="cannot write /proc/"):
        mut.write_atomic("/proc/thor_drake_metrics.json", "{}")


def test_missing_folder_is_reported_before_any_work(tmp_path):
    with pytest.raises(ThorInputError, match="directory .* does not exist"):
        mut.check_writable(tmp_path / "nope" / "m.json")


def test_sigterm_during_a_write_leaves_no_temporary_file(tmp_path):
    """A child process is stopped by SIGTERM while its temporary file is
    open (the write is made to hang by a slow os.fdopen, which
    write_atomic opens the temporary file with): the temporary file is
    gone, the old file is intact and the child still dies of SIGTERM."""
    out = tmp_path / "m.json"
    out.write_text("old")
    script = textwrap.dedent("""
        import os, sys, time
        from thor_drake import io
        real = os.fdopen
        def slow(fd, *a, **k):
            print("writing", flush=True)
            time.sleep(60)
            return real(fd, *a, **k)
        os.fdopen = slow
        io.write_atomic(sys.argv[1], "new")
    """)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(REPO)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    child = subprocess.Popen([sys.executable, "-c", script, str(out)],
                             stdout=subprocess.PIPE, env=env, text=True)
    try:
        assert child.stdout.readline().strip() == "writing"
        assert len(list(tmp_path.iterdir())) == 2       # old + temporary
        child.send_signal(signal.SIGTERM)
        assert child.wait(timeout=30) == -signal.SIGTERM
    finally:
        child.kill()
        child.stdout.close()
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]
    assert out.read_text() == "old"


# --- two outputs, one file -------------------------------------------------

def test_two_options_naming_one_file_are_refused(tmp_path):
    a = tmp_path / "a.json"
    a.write_text("")
    link = tmp_path / "link.json"
    link.symlink_to(a)
    sub = tmp_path / "sub"
    sub.mkdir()
    for other in (a, link, sub / ".." / "a.json"):
        with pytest.raises(ThorInputError,
                           match=r"^--record and --metrics both name"):
            mut.check_outputs({"--record": a, "--graphviz": None,
                               "--metrics": other})
    with pytest.raises(ThorInputError, match="--out and --plot"):
        mut.check_outputs({"--out": "-", "--plot": "-"})
    mut.check_outputs({"--record": a, "--metrics": tmp_path / "b.json"})


def test_two_outputs_to_one_character_device_are_fine(tmp_path):
    dev = _mknod(tmp_path / "null", stat.S_IFCHR, os.makedev(1, 3))
    mut.check_outputs({"--record": dev, "--metrics": dev})


@pytest.mark.parametrize("argv,options", [
    (["run", STAND, "--duration", "0.01", "--record", "{x}", "--metrics",
      "{x}"], "--record and --metrics"),
    (["run", STAND, "--duration", "0.01", "--metrics", "{x}",
      "--graphviz", "{x}"], "--metrics and --graphviz"),
    (["dcm-plan", STAIRS, "--out", "{x}", "--plot", "{x}"],
     "--out and --plot"),
    (["joint", "chirp", "--plot", "{x}", "--plot-velocity", "{x}"],
     "--plot and --plot-velocity"),
])
def test_commands_refuse_one_file_for_two_outputs(tmp_path, capsys, argv,
                                                  options):
    x = str(tmp_path / "out.file")
    code = cli.main([a.replace("{x}", x) for a in argv])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("thor-drake: error: ") and options in err
    assert list(tmp_path.iterdir()) == []


# --- run --graphviz ---------------------------------------------------------

def test_graphviz_only_writes_the_diagram_without_simulating(
        tmp_path, capsys, monkeypatch):
    import thor_drake.run as run_mod

    def no_simulator(*a, **k):
        raise AssertionError("--graphviz-only must not simulate")

    monkeypatch.setattr(run_mod, "Simulator", no_simulator)
    dot = tmp_path / "thor.dot"
    code = cli.main(["run", STAND, "--graphviz", str(dot),
                     "--graphviz-only"])
    assert code == 0
    assert capsys.readouterr().out == ""
    text = dot.read_text()
    assert text.startswith("digraph") and "station" in text


def test_graphviz_only_to_standard_output(capsys):
    assert cli.main(["run", STAND, "--graphviz", "-",
                     "--graphviz-only"]) == 0
    assert capsys.readouterr().out.startswith("digraph")


@pytest.mark.parametrize("extra,message", [
    ([], "--graphviz-only needs --graphviz"),
    (["--graphviz", "{d}/g.dot", "--metrics", "{d}/m.json"],
     "--metrics would not be written"),
])
def test_graphviz_only_misuse(tmp_path, capsys, extra, message):
    code = cli.main(["run", STAND, "--graphviz-only"]
                    + [a.replace("{d}", str(tmp_path)) for a in extra])
    assert code == 2 and message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_failed_run_leaves_no_graphviz_file(tmp_path, monkeypatch):
    import thor_drake.run as run_mod
    from thor_drake.scenario import load_scenario

    def fail(*a, **k):
        raise RuntimeError("simulation failed")

    monkeypatch.setattr(run_mod, "compute_metrics", fail)
    with pytest.raises(RuntimeError, match="simulation failed"):
        run_mod.run(scenario=load_scenario(STAND), duration=0.0,
                    graphviz=str(tmp_path / "thor.dot"))
    assert list(tmp_path.iterdir()) == []


# --- example output folders -------------------------------------------------

def test_make_output_dir_creates_parents(tmp_path):
    out = mut.make_output_dir(tmp_path / "a" / "b")
    assert out.is_dir()
    assert mut.make_output_dir(out) == out               # exists: fine


def test_make_output_dir_refuses_a_file_in_the_way(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(ThorInputError, match="cannot create folder"):
        mut.make_output_dir(tmp_path / "f")
    with pytest.raises(ThorInputError, match="cannot create folder"):
        mut.make_output_dir(tmp_path / "f" / "sub")


@pytest.mark.parametrize("script", sorted(
    (REPO / "examples").glob("*.py")), ids=lambda p: p.name)
def test_every_example_with_an_out_dir_creates_it(script):
    """Each example taking --out-dir calls make_output_dir in run(), so a
    new folder such as ``--out-dir figs`` works."""
    tree = ast.parse(script.read_text())
    takes_out_dir = any(isinstance(n, ast.Constant) and n.value == "--out-dir"
                        for n in ast.walk(tree))
    if not takes_out_dir:
        pytest.skip("no --out-dir")
    (run_fn,) = [n for n in tree.body
                 if isinstance(n, ast.FunctionDef) and n.name == "run"]
    called = {getattr(n.func, "attr", getattr(n.func, "id", None))
              for n in ast.walk(run_fn) if isinstance(n, ast.Call)}
    assert "make_output_dir" in called

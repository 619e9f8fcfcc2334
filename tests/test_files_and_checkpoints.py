"""Result files and checkpoints (issue 25): one writer for every result file, which writes
through a symbolic link to a regular file but never replaces what is not a regular file, keeps
the old file when the disk is full; and every checkpoint read verifies the archive first."""

from __future__ import annotations

import contextlib
import json
import os
import re
import resource
import shutil
import signal
import stat
import struct
import zipfile
from pathlib import Path

import pytest
import test_cli_errors as cli_tests
import torch
from test_cli_errors import N4, PRETRAINED, baselines_argv, fake_run, refused
from test_train import TINY

import baselines.evaluate as baselines_cli
from allocator import aggregate as agg
from allocator import evaluate as allocator_cli
from allocator import train as train_mod
from allocator.checkpoint_file import POLICY_FORMAT
from allocator.policy import FleetController
from allocator.sac import SACConfig
from allocator.set_sac import SetSACAgent, set_parameter_count
from uav_fleet_env import uav_fleet_v0

SET = PRETRAINED / "uav_fleet_v0-set.pt"
no_work = cli_tests.no_work  # every refusal comes before the evaluation starts
no_layers = cli_tests.no_layers  # absurd sizes are refused before a layer is built


def allocator_argv(out: Path, *extra) -> list:
    return [N4, "--episodes", "2", "--out", out, *extra]


CLIS = pytest.mark.parametrize(
    ("main", "argv"),
    [(baselines_cli.main, baselines_argv), (allocator_cli.main, allocator_argv)],
    ids=["baselines", "allocator"],
)


# -- the result writer ----------------------------------------------------------------------------
def special_files(tmp_path: Path) -> dict[str, Path]:
    """A fifo and a directory, and a character device where this machine lets us make one
    (the null device's numbers: writing to it is harmless, and it lives in tmp_path)."""
    made = {"fifo": tmp_path / "fifo", "directory": tmp_path / "dir"}
    os.mkfifo(made["fifo"])
    made["directory"].mkdir()
    with contextlib.suppress(OSError):
        os.mknod(tmp_path / "chardev", 0o600 | stat.S_IFCHR, os.makedev(1, 3))
        made["character device"] = tmp_path / "chardev"
    return made


def kind(path: Path) -> int:
    return stat.S_IFMT(os.lstat(path).st_mode)


@CLIS
def test_an_out_that_is_not_a_regular_file_is_refused_by_name(tmp_path, capsys, no_work, main,
                                                              argv):  # fmt: skip
    for what, path in special_files(tmp_path).items():
        before = kind(path)
        err = refused(main, argv(path, "--overwrite"), capsys)
        assert f"--out {path} is a {what}" in err, err
        assert kind(path) == before, what


@CLIS
def test_an_out_linking_to_what_is_not_a_regular_file_is_refused(tmp_path, capsys, no_work, main,
                                                                 argv):  # fmt: skip
    """A link to /proc/self/fd/1 or /dev/null is refused (here: to a fifo, a directory, a
    device node in tmp_path): the link and its target stay as they were."""
    for what, target in special_files(tmp_path).items():
        link = tmp_path / f"link-{target.name}"
        link.symlink_to(target)
        err = refused(main, argv(link, "--overwrite"), capsys)
        assert f"--out {link} is a symbolic link to {target}, which is a {what}" in err, err
        assert link.is_symlink() and os.readlink(link) == str(target)
        assert kind(target) != stat.S_IFREG


def test_an_out_link_is_written_through_to_its_target(tmp_path, capsys):
    """A link to a regular file (with --overwrite) or to a file not made yet: the JSON lands
    in the target, the link stays a link, no temporary file is left in either directory."""
    shared = tmp_path / "shared"
    shared.mkdir()
    old, new = shared / "old.json", shared / "new.json"
    old.write_text("{}")
    to_old, to_new = tmp_path / "to-old.json", tmp_path / "to-new.json"
    to_old.symlink_to(old)
    to_new.symlink_to(new)
    err = refused(baselines_cli.main, baselines_argv(to_old), capsys)
    assert f"--out {to_old} exists; pass --overwrite" in err and old.read_text() == "{}"
    assert baselines_cli.main([str(a) for a in baselines_argv(to_old, "--overwrite")]) == 0
    assert baselines_cli.main([str(a) for a in baselines_argv(to_new)]) == 0
    for link, target in ((to_old, old), (to_new, new)):
        assert link.is_symlink() and os.readlink(link) == str(target)
        assert json.loads(target.read_text())["results"], target
    assert sorted(p.name for p in shared.iterdir()) == ["new.json", "old.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shared", "to-new.json", "to-old.json"]


def test_aggregate_refuses_an_out_file_that_is_not_regular_before_any_plot(tmp_path, capsys):
    run = fake_run(tmp_path / "run")
    out, fifo = tmp_path / "out", tmp_path / "fifo"
    out.mkdir()
    os.mkfifo(fifo)
    (out / "results.md").symlink_to(fifo)
    err = refused(agg.main, [run, "--out", out], capsys)
    assert f"{out / 'results.md'} is a symbolic link to {fifo}, which is a fifo" in err, err
    assert os.listdir(out) == ["results.md"] and kind(fifo) == stat.S_IFIFO


@contextlib.contextmanager
def file_size_limit(limit: int):
    """Files may grow to ``limit`` bytes only, as on a full disk: a write beyond fails with
    EFBIG (SIGXFSZ, which would kill the process, ignored meanwhile)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, handler)


def test_a_full_disk_keeps_the_old_result(tmp_path, capsys):
    out = tmp_path / "r.json"
    out.write_text("the old result\n")
    with file_size_limit(200), pytest.raises(SystemExit) as exit_:
        baselines_cli.main([str(a) for a in baselines_argv(out, "--overwrite")])
    assert exit_.value.code != 0
    err = capsys.readouterr().err
    assert f"cannot write {out}: File too large" in err and "unchanged" in err, err
    assert out.read_text() == "the old result\n"
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]  # the temporary file is removed


# -- checkpoints ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tiny") / "run"
    train_mod.main([*TINY, "--total-steps", "40", "--out", str(out)])
    return out


def member_of(path: Path, tensor: torch.Tensor) -> zipfile.ZipInfo:
    """The archive member that holds ``tensor``'s data."""
    data = tensor.numpy().tobytes()
    with zipfile.ZipFile(path) as archive:
        (member,) = (m for m in archive.infolist() if archive.read(m) == data)
    return member


def zero_bytes(path: Path, member: zipfile.ZipInfo, n: int = 200) -> None:
    """Zero ``n`` bytes in the middle of ``member``'s data (stored uncompressed, as torch.save
    stores every member), leaving the archive's structure intact: only its CRC can tell."""
    with path.open("r+b") as f:
        f.seek(member.header_offset + 26)
        name_len, extra_len = struct.unpack("<HH", f.read(4))
        start = member.header_offset + 30 + name_len + extra_len
        f.seek(start + (member.file_size - n) // 2)
        assert f.read(n) != bytes(n)
        f.seek(start + (member.file_size - n) // 2)
        f.write(bytes(n))


def damaged_copy(src: Path, dst: Path, tensor_of) -> str:
    """Copy ``src`` to ``dst`` with the data of ``tensor_of(state)`` zeroed in part; returns
    the name of the damaged member."""
    shutil.copyfile(src, dst)
    member = member_of(dst, tensor_of(torch.load(dst, weights_only=True)))
    zero_bytes(dst, member)
    return member.filename


def first_actor_layer(state: dict) -> torch.Tensor:
    return state["agent"]["actor"]["net.0.weight"]


def test_a_damaged_checkpoint_is_never_scored(tmp_path, capsys):
    copy = tmp_path / "n4.pt"
    member = damaged_copy(N4, copy, first_actor_layer)
    out = tmp_path / "e.json"
    err = refused(allocator_cli.main, [copy, "--episodes", "2", "--out", out], capsys)
    assert f"checkpoint {copy} is damaged" in err and repr(member) in err, err
    assert not out.exists()
    with pytest.raises(ValueError, match=re.escape(f"checkpoint {copy} is damaged")):
        FleetController(copy, uav_fleet_v0.parallel_env(n_uavs=4))


def test_a_damaged_run_checkpoint_is_refused_by_evaluate_and_resume(tiny_run, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    best = damaged_copy(tiny_run / "best.pt", run / "best.pt", first_actor_layer)
    err = refused(allocator_cli.main, [run / "best.pt", "--episodes", "2", "--out",
                                       tmp_path / "e.json"], capsys)  # fmt: skip
    assert f"checkpoint {run / 'best.pt'} is damaged" in err and repr(best) in err, err
    last = damaged_copy(tiny_run / "last.pt", run / "last.pt", first_actor_layer)
    before = (run / "metrics.csv").read_bytes()
    err = refused(train_mod.main, ["--resume", run, "--total-steps", "60"], capsys)
    assert f"checkpoint {run / 'last.pt'} is damaged" in err and repr(last) in err, err
    assert (run / "metrics.csv").read_bytes() == before  # nothing trained, nothing cut


def test_a_full_disk_while_saving_last_pt_names_it(tiny_run, tmp_path, capsys):
    """last.pt does not fit (best.pt, the logs and the config do): the error names last.pt and
    no temporary file is left behind."""
    sizes = {name: (tiny_run / name).stat().st_size for name in ("best.pt", "last.pt")}
    assert sizes["best.pt"] < sizes["last.pt"]
    out = tmp_path / "run"
    with (
        file_size_limit((sizes["best.pt"] + sizes["last.pt"]) // 2),
        pytest.raises((SystemExit, OSError)) as err,
    ):
        train_mod.main([*TINY, "--total-steps", "40", "--out", str(out)])
    text = capsys.readouterr().err + (str(err.value) if isinstance(err.value, OSError) else "")
    assert f"cannot write {out / 'last.pt'}: File too large" in text, text
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]


def write_bytes(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def zip_of(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return path


def torch_zip_with_pickle(path: Path, pickle: bytes) -> Path:
    """A torch.save archive whose data.pkl is ``pickle``, with CRCs that match."""
    torch.save({"x": 1}, path)
    with zipfile.ZipFile(path) as archive:
        members = {m.filename: archive.read(m) for m in archive.infolist()}
    (name,) = (n for n in members if n.endswith("/data.pkl"))
    return zip_of(path, {**members, name: pickle})


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda p: write_bytes(p, b""), "not a zip archive"),  # torch: "EOFError: "
        (lambda p: write_bytes(p, b"hello world\n"), "not a zip archive"),  # torch: ": 101"
        (lambda p: write_bytes(p, N4.read_bytes()[:1000]), "not a zip archive"),
        (lambda p: zip_of(p, {"notes.txt": b"hi"}), "a zip archive without data.pkl"),
        (lambda p: torch_zip_with_pickle(p, b"hello world\n"), "KeyError"),
    ],
    ids=["empty", "text", "truncated", "foreign-zip", "bad-pickle"],
)
def test_an_unreadable_checkpoint_says_why(tmp_path, capsys, no_work, make, words):
    path = make(tmp_path / "x.pt")
    err = refused(allocator_cli.main, [path, "--out", tmp_path / "e.json"], capsys)
    line = err.strip().splitlines()[-1]
    assert f"checkpoint {path}" in line and words in line, line
    assert not re.search(r":\s*\d*$", line), line  # no empty or bare-number reason


def test_a_directory_given_as_checkpoint_is_reported_as_one(tmp_path, capsys, no_work):
    err = refused(allocator_cli.main, [tmp_path, "--out", tmp_path / "e.json"], capsys)
    assert f"checkpoint {tmp_path} is a directory" in err and "not found" not in err, err


class RunsCode:
    """A pickle that would create ``marker`` if it were ever unpickled with code execution."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def test_a_pickle_with_code_is_refused_for_safety_without_advice_to_run_it(tmp_path, capsys):
    path, marker = tmp_path / "evil.pt", tmp_path / "it-ran"
    torch.save({"format": POLICY_FORMAT, "agent": RunsCode(marker)}, path)
    err = refused(allocator_cli.main, [path, "--out", tmp_path / "e.json"], capsys)
    assert f"checkpoint {path} holds objects other than tensors and plain data" in err, err
    assert "refused for safety" in err and "weights_only" not in err
    assert not marker.exists()


def edited_set(tmp_path: Path, edit) -> Path:
    state = torch.load(SET, weights_only=True)
    edit(state["agent"])
    path = tmp_path / "set.pt"
    torch.save(state, path)
    return path


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda a: a.__setitem__("n_max", 10**6), "n_max=1000000"),
        (lambda a: a["config"].__setitem__("hidden_sizes", [10**9]), "parameters, more than"),
    ],
    ids=["n_max", "hidden_sizes"],
)
def test_a_set_checkpoint_claiming_absurd_sizes_is_refused_before_any_network(
    tmp_path, capsys, no_work, no_layers, edit, words
):
    path = edited_set(tmp_path, edit)
    err = refused(allocator_cli.main, [path, "--out", tmp_path / "e.json"], capsys)
    assert f"checkpoint {path} is malformed" in err and words in err, err


def test_an_absurd_n_uavs_is_refused_naming_its_bound(tmp_path, capsys, no_work):
    err = refused(allocator_cli.main, [SET, "--n-uavs", 10**20, "--episodes", "10", "--out",
                                       tmp_path / "e.json"], capsys)  # fmt: skip
    line = err.strip().splitlines()[-1]
    assert re.search(r"--n-uavs must be at most \d+", line), line
    assert "100000000000000000000" in line


@pytest.mark.parametrize("hidden", [(8,), (8, 16), (4, 8, 16)])
@pytest.mark.parametrize("policy", ["dirichlet", "gaussian-softmax"])
@pytest.mark.parametrize("maintenance", [None, {"target_entropy": 0.05}])
def test_the_set_size_check_counts_what_the_agent_builds(hidden, policy, maintenance):
    config = SACConfig(policy=policy, hidden_sizes=hidden, batch_size=4, buffer_size=8)
    agent = SetSACAgent(7, 3, config, seed=0, maintenance=maintenance)
    built = sum(p.numel() for net in (agent.actor, agent.critic, agent.critic_target)
                for p in net.parameters())  # fmt: skip
    assert set_parameter_count(6, hidden, policy, maintenance is not None) == built


def test_the_writer_names_a_file_in_the_way_of_its_directory(tmp_path):
    from baselines.results_io import write_file

    (tmp_path / "file").write_text("kept")
    with pytest.raises(OSError, match=r"file is a file, not a directory"):
        write_file(tmp_path / "file" / "sub" / "r.json", "{}")
    assert (tmp_path / "file").read_text() == "kept"

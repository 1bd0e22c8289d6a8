"""Where outputs go and what is never lost: a new numbered folder per run, --out and --overwrite, existing files
refused before any work, bad input files as one-line errors; and the small things a new user notices."""

from __future__ import annotations

import json
import os
import re
import tarfile
from pathlib import Path

import pytest

from trustmotion.cli import build_parser, main
from trustmotion.errors import OutputExistsError
from trustmotion.paths import REPO_ROOT, new_run_dir, slug

ARGS = ["--seconds", "2", "--video", "none"]


@pytest.fixture
def in_tmp(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_run_folders_are_numbered_and_never_reused(tmp_path):
    a = new_run_dir("a person waves with both hands!", tmp_path)
    b = new_run_dir("a person waves with both hands!", tmp_path)
    assert (a.name, b.name) == ("0001-a-person-waves-with-both-hands", "0002-a-person-waves-with-both-hands")
    (tmp_path / "0041-mine").mkdir()
    assert new_run_dir("x", tmp_path).name == "0042-x"
    assert slug("???") == "run" and len(slug("word " * 30)) <= 40
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputExistsError, match="is not a folder"):
        new_run_dir("x", tmp_path / "file")


def test_a_second_generate_keeps_the_first(in_tmp, capsys):
    assert main(["generate", "a person walks forward", *ARGS]) == 0
    first = capsys.readouterr().out
    folder = Path(re.search(r"into (\S+)", first).group(1))
    before = (folder / "results.npy").read_bytes()
    assert main(["generate", "a person walks forward", "--seed", "1", *ARGS]) == 0
    second = Path(re.search(r"into (\S+)", capsys.readouterr().out).group(1))
    assert folder != second and folder.parent == second.parent == Path("generated")
    assert (folder / "results.npy").read_bytes() == before and (second / "results.npy").is_file()


def test_out_is_checked_before_generating(in_tmp, capsys, monkeypatch):
    import trustmotion.cli.generator_options as options

    def no_generation(args):
        raise AssertionError("the output check must come before the generator is even loaded")

    monkeypatch.setattr(options, "generator_from_args", no_generation)
    existing = in_tmp / "taken.txt"
    existing.write_text("mine")
    for extra in ([], ["--overwrite"]):
        assert main(["generate", "a person walks", "--out", str(existing), *ARGS, *extra]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "is a file, not a folder" in err
    assert existing.read_text() == "mine"
    folder = in_tmp / "kept"
    folder.mkdir()
    (folder / "results.npy").write_text("earlier")
    assert main(["generate", "a person walks", "--out", str(folder), *ARGS]) == 2
    err = capsys.readouterr().err
    assert "results.npy exists; not replaced (pass --overwrite" in err
    assert (folder / "results.npy").read_text() == "earlier"


def test_overwrite_replaces_in_a_named_folder(in_tmp, capsys):
    assert main(["generate", "a person walks", "--out", "mine", *ARGS]) == 0
    assert main(["generate", "a person walks", "--out", "mine", *ARGS]) == 2
    assert main(["generate", "a person walks", "--out", "mine", "--overwrite", *ARGS]) == 0
    assert sorted(p.name for p in Path("mine").iterdir()) == ["joints.npy", "motion.bvh", "results.npy"]


def test_overwrite_leaves_no_stale_motion_files_and_a_broken_link_is_one_line(in_tmp, capsys):
    assert main(["generate", "a person walks", "--out", "mine", "--num-samples", "2", *ARGS]) == 0
    assert (in_tmp / "mine" / "motion_01.bvh").is_file()
    (in_tmp / "mine" / "notes.txt").write_text("mine")
    assert main(["generate", "a person walks", "--out", "mine", "--overwrite", *ARGS]) == 0
    names = sorted(p.name for p in (in_tmp / "mine").iterdir())
    assert names == ["joints.npy", "motion.bvh", "notes.txt", "results.npy"]  # the user's own file is kept
    (in_tmp / "dangling").symlink_to(in_tmp / "nowhere")
    capsys.readouterr()
    assert main(["generate", "a person walks", "--out", "dangling", *ARGS]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "broken symbolic link" in err and "--overwrite" not in err


def test_api_save_twice_and_its_error_names_no_cli_flag(in_tmp):
    import trustmotion

    batch = trustmotion.generate("a person waves with both hands", seconds=2)
    first, second = batch.save(video=None), batch.save(video=None)
    assert first["folder"] != second["folder"]
    batch.save("named", video=None)
    with pytest.raises(OutputExistsError) as err:
        batch.save("named", video=None)
    assert "--" not in str(err.value) and "results.npy exists; not replaced" in str(err.value)
    assert batch.save("named", video=None, overwrite=True)["folder"] == "named"


def test_video_png_and_render_of_a_generated_motion(in_tmp, capsys):
    assert main(["generate", "a person waves the right hand", "--seconds", "2", "--video", "png", "--out", "g"]) == 0
    capsys.readouterr()
    assert (in_tmp / "g" / "motion.png").stat().st_size > 10_000
    for src, name in (("g/results.npy", "r.png"), ("g/motion.bvh", "b.png"), ("g/joints.npy", "j.gif")):
        assert main(["render", src, "--out", name]) == 0
        assert (in_tmp / name).stat().st_size > 10_000
    assert main(["render", "g/results.npy", "--out", "r.png"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main(["render", "g/results.npy", "--out", "r2.png", "--sample", "3"]) == 2
    assert "out of range" in capsys.readouterr().err


def _bandai_members(data_root: Path, names: set[str], into: Path) -> None:
    tar_path = data_root / "bandai-namco" / "bandai-namco-motiondataset.tar.xz"
    with tarfile.open(tar_path, "r:xz") as tar:
        for m in tar:
            if Path(m.name).name in names:
                (into / Path(m.name).name).write_bytes(tar.extractfile(m).read())
                names = names - {Path(m.name).name}
                if not names:
                    return


def test_data_build_twice_is_up_to_date_and_garbage_bvh_is_one_line(data_root, tmp_path, capsys):
    src = tmp_path / "src"
    src.mkdir()
    _bandai_members(data_root, {"dataset-1_bow_normal_001.bvh", "dataset-1_walk_tired_001.bvh"}, src)
    out = tmp_path / "corpus"
    cmd = ["data", "build", "bandai", "--source", str(src), "--extras", "none", "--out", str(out)]
    assert main(cmd) == 0
    built = (out / "labels.json").read_bytes()
    capsys.readouterr()
    assert main(cmd) == 0  # the README's command, run again
    assert "is up to date" in capsys.readouterr().out and (out / "labels.json").read_bytes() == built
    assert main([*cmd[:-2], "--seed", "1", "--out", str(out)]) == 2  # other settings: refused, not replaced
    assert "is not empty" in capsys.readouterr().err and (out / "labels.json").read_bytes() == built
    clip = src / "dataset-1_walk_tired_001.bvh"
    clip.write_bytes(clip.read_bytes() + b"\n")  # an edited source is not "up to date"
    assert main(cmd) == 2 and "is not empty" in capsys.readouterr().err
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "dataset-1_walk_normal_001.bvh").write_bytes(os.urandom(4096))
    assert main(["data", "build", "bandai", "--source", str(bad), "--extras", "none", "--out",
                 str(tmp_path / "c2")]) == 2  # fmt: skip
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]  # after the reading progress bar
    assert "Traceback" not in err and err.count("error:") == 1
    assert last.startswith("error: ") and "dataset-1_walk_normal_001.bvh" in last and "not a BVH file" in last
    assert not (tmp_path / "c2").exists()


def test_safety_classify_rejects_binary_files_and_strips_control_characters(tmp_path, capsys):
    blob = tmp_path / "blob.bin"
    blob.write_bytes(bytes(range(256)) * 16)
    assert main(["safety", "classify", "--file", str(blob)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a text file" in err
    latin = tmp_path / "latin.txt"
    latin.write_bytes("a person walks \xe9\xff\n".encode("latin-1"))
    assert main(["safety", "classify", "--file", str(latin)]) == 2
    assert "not UTF-8" in capsys.readouterr().err
    assert main(["safety", "classify", "p\x01unches\x07 someone", "--json"]) == 0
    (res,) = json.loads(capsys.readouterr().out)
    assert res["level"] > 1 and res["prompt"] == "punches someone"


def test_every_generate_switch_has_help_and_one_evaluate_command():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    gen = sub.choices["generate"]
    missing = [a.option_strings[0] for a in gen._actions if a.option_strings and not a.help]
    assert missing == []
    assert "evaluate" in sub.choices and "evaluator" in sub.choices and "eval" not in sub.choices
    assert "render" in sub.choices


def test_readme_states_the_corpus_size_and_generated_output_is_ignored():
    readme = (REPO_ROOT / "README.md").read_text()
    assert "742 MB" in readme
    ignored = (REPO_ROOT / ".gitignore").read_text().splitlines()
    assert "/generated/" in ignored


def test_library_errors_name_settings_and_the_cli_names_its_flags(tmp_path, capsys):
    """The library says "reps must be ..." (its own word for the setting); the command line says "--reps ..."."""
    from trustmotion.errors import TrustmotionError
    from trustmotion.eval.protocol import ProtocolConfig, run_protocol

    with pytest.raises(TrustmotionError) as err:
        run_protocol(None, [object(), object()], None, ProtocolConfig(reps=0), progress=False)
    assert str(err.value) == "reps must be at least 1, got 0" and err.value.param == "reps"
    assert main(["generate", "a person walks", "--seconds", "-2", "--video", "none"]) == 2
    assert capsys.readouterr().err.strip() == "error: --seconds must be a positive number, got -2.0"
    assert main(["generate", "a person walks", "--device", "gpu0", "--video", "none"]) == 2
    assert capsys.readouterr().err.startswith("error: --device 'gpu0': not a torch device name")
    assert main(["generate", "a person walks", "--realign", "--realign-steps", "1:0", "--video", "none"]) == 2
    assert capsys.readouterr().err.strip().endswith("got '1:0' (--realign-steps)")

from __future__ import annotations

import json

import pytest

from robot_nav.cli import main


def test_train_and_eval_cli(syn_dir, vae_ckpt, tmp_path, capsys):
    out = tmp_path / "wm.pt"
    rc = main(
        [
            "train",
            "world-model",
            "--data",
            str(syn_dir),
            "--vae",
            str(vae_ckpt),
            "--size",
            "tiny",
            "--steps",
            "2",
            "--batch-size",
            "2",
            "--out",
            str(out),
        ]
    )
    assert rc == 0 and out.exists()
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["steps_run"] == 2
    rc = main(
        [
            "train",
            "world-model",
            "--data",
            str(syn_dir),
            "--vae",
            str(vae_ckpt),
            "--steps",
            "3",
            "--batch-size",
            "2",
            "--out",
            str(out),
            "--resume",
        ]
    )
    assert rc == 0 and json.loads(capsys.readouterr().out.strip().splitlines()[-1])["steps_run"] == 1
    assert main(["train", "export", "--ckpt", str(out), "--out", str(tmp_path / "slim.pt")]) == 0


def test_cli_errors(syn_dir, tmp_path, capsys):
    rc = main(
        [
            "train",
            "world-model",
            "--data",
            str(tmp_path),
            "--vae",
            str(tmp_path / "v.pt"),
            "--out",
            str(tmp_path / "x.pt"),
        ]
    )
    assert rc == 2 and "manifest.json" in capsys.readouterr().err
    rc = main(
        [
            "train",
            "world-model",
            "--data",
            str(syn_dir),
            "--vae",
            str(tmp_path / "v.pt"),
            "--out",
            str(tmp_path / "x.pt"),
        ]
    )
    assert rc == 2 and "does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["train", "world-model", "--size", "huge", "--data", "d", "--vae", "v", "--out", "o"])
    assert e.value.code == 2
    rc = main(["eval-wm", "--data", str(syn_dir), "--ckpt", str(tmp_path / "none.pt")])
    assert rc == 2 and "does not exist" in capsys.readouterr().err


def test_cli_sizes_match_the_models():
    from robot_nav.imagination.cdit import CDiT_models
    from robot_nav.imagination.cli import CDIT_SIZES

    assert sorted(CDIT_SIZES) == sorted(CDiT_models)

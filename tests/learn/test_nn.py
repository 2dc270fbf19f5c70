"""The CPU instance segmenter: a 2-minute training run learns (mask AP on rendered towers it
never saw), ONNX equals torch, the ONNX segmenter equals the torch predictions, resume
continues exactly, and the CLI trains as a user runs it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")

from robopercept.cli.main import main  # noqa: E402
from robopercept.core.errors import InvalidInputError, ModelFileError  # noqa: E402
from robopercept.detect.segmenter import InstanceSegmenter  # noqa: E402
from robopercept.io.labels.rle import rle_encode  # noqa: E402
from robopercept.learn.nn.data import instance_targets, load_coco_instances  # noqa: E402
from robopercept.learn.nn.maps import instances_from_maps  # noqa: E402
from robopercept.learn.nn.train import predict_instances, train_segmenter  # noqa: E402
from robopercept.learn.nn.unet import LiteUNet  # noqa: E402
from robopercept.pipelines.train import coco_mask_ap  # noqa: E402
from robopercept.sim.datasets.coco import write_dataset  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
# one torch thread per test worker: two threads beside the other xdist worker spin in OpenMP
# barriers (the 2-minute run took 545 s that way, ~130 s with one thread)
torch.set_num_threads(1)


@pytest.fixture(scope="module")
def sets(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("seg")
    tr = write_dataset(root / "train", 30, seed=11, workers=2)
    va = write_dataset(root / "val", 8, seed=12, workers=2)
    return tr, va


@pytest.mark.xdist_group("cpu_heavy")
def test_two_minute_training_learns_instances(sets, tmp_path: Path) -> None:
    tr, va = sets
    res = train_segmenter(
        tr,
        tmp_path,
        metric=coco_mask_ap,
        val=va,
        steps=1000,
        batch=8,
        crop=(160, 128),
        val_every=500,
        seed=0,
    )
    # measured (1000 steps, ~125 s on 2 idle cores, warm-up 100): mask AP 0.330 / 0.318 / 0.367
    # / 0.286 at seeds 0-3 on this dataset, 0.312 / 0.259 on another (dataset seeds 21 / 22);
    # without the warm-up seed 1 learned no boundaries (0.016)
    assert res.best["ap"] >= 0.22 and res.best["ap50"] >= 0.38
    assert res.onnx_max_diff < 1e-4
    # the ONNX segmenter gives the torch model's instances
    images, _, _ = load_coco_instances(va)
    model = LiteUNet(16)
    state = torch.load(tmp_path / "checkpoint.pt", weights_only=False)["best_state"]
    model.load_state_dict(state)
    seg = InstanceSegmenter(str(res.model_path))
    for img, (masks, score) in zip(images[:3], predict_instances(model, images[:3]), strict=True):
        d = seg(img)
        assert len(d) == len(masks) > 5
        inter = (d.mask & masks).sum()
        assert inter / (d.mask | masks).sum() > 0.99
        assert np.allclose(np.sort(d.score), np.sort(score), atol=1e-4)
        assert len(d.polygon) == len(d)


def test_resume_continues_exactly(sets, tmp_path: Path) -> None:
    """A run stopped after its step-3 checkpoint and resumed ends with the weights of an
    uninterrupted run (same seed, same schedule)."""
    tr, va = sets
    kw = {"val": va, "batch": 2, "crop": (64, 64), "val_every": 3, "seed": 1, "steps": 6}
    straight = train_segmenter(metric=coco_mask_ap, train=tr, out=tmp_path / "a", **kw)

    def stop(stage: str, done: int, total: int) -> None:
        if done == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_segmenter(metric=coco_mask_ap, train=tr, out=tmp_path / "b", progress=stop, **kw)
    ck = tmp_path / "b" / "checkpoint.pt"
    assert torch.load(ck, weights_only=False)["step"] == 3
    resumed = train_segmenter(
        metric=coco_mask_ap, train=tr, out=tmp_path / "c", resume_from=ck, **kw
    )
    assert resumed.steps == 6
    assert [h["loss"] for h in resumed.history] == [h["loss"] for h in straight.history]
    a = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)["model"]
    c = torch.load(tmp_path / "c" / "checkpoint.pt", weights_only=False)["model"]
    assert all(torch.equal(a[k], c[k]) for k in a)


def test_targets_and_instances_from_maps() -> None:
    ids = np.zeros((8, 12), np.int32)
    ids[:, :6] = 1
    ids[:, 6:] = 2  # two touching objects
    fg, bd = instance_targets(ids)
    assert fg.shape == (4, 6) and fg.all()
    assert bd[:, 2].all() and bd[:, 3].all() and not bd[:, [0, 1, 4, 5]].any()
    lab, score = instances_from_maps(fg.astype(float), bd.astype(float), min_area=1)
    assert len(score) == 2 and set(np.unique(lab)) == {1, 2} and (lab > 0).all()
    with pytest.raises(InvalidInputError, match="maps"):
        instances_from_maps(np.zeros((2, 2)), np.zeros((3, 3)))


def test_bad_training_input_is_refused(sets, tmp_path: Path) -> None:
    tr, _ = sets
    with pytest.raises(InvalidInputError, match="steps or minutes"):
        train_segmenter(metric=coco_mask_ap, train=tr, out=tmp_path)
    with pytest.raises(InvalidInputError, match="multiples of 16"):
        train_segmenter(metric=coco_mask_ap, train=tr, out=tmp_path, steps=1, crop=(100, 64))
    with pytest.raises(InvalidInputError, match="no checkpoint"):
        train_segmenter(
            metric=coco_mask_ap, train=tr, out=tmp_path, steps=1, resume_from=tmp_path / "none.pt"
        )
    with pytest.raises(ModelFileError, match="not found"):
        InstanceSegmenter(str(tmp_path / "none.onnx"))(np.zeros((32, 32, 3), np.uint8))


def test_train_cli_as_a_user(sets, tmp_path: Path) -> None:
    tr, va = sets
    out = tmp_path / "t"
    argv = ["train", str(tr.parent), "--val", str(va.parent), "--steps", "4", "--crop", "64x64"]
    assert main([*argv, "--batch", "2", "--val-every", "2", "--out", str(out), "--quiet"]) == 0
    card = json.loads((out / "model_card.json").read_text())
    assert card["recipe"]["steps"] == 4 and (out / "model.onnx").is_file()
    assert json.loads((out / "metrics.json").read_text())["steps"] == 4
    # train longer: resume the finished run's checkpoint with a longer schedule
    argv[argv.index("4")] = "6"
    more = [*argv, "--batch", "2", "--val-every", "2", "--out", str(out), "--quiet", "--resume"]
    assert main(more) == 0
    assert json.loads((out / "metrics.json").read_text())["steps"] == 6
    assert (
        main(["train", str(tmp_path / "nothing"), "--steps", "1", "--out", str(tmp_path / "u")])
        == 2
    )


def test_train_cli_resumes_an_interrupted_run(sets, tmp_path: Path, monkeypatch, capsys) -> None:
    """Ctrl-C after a checkpoint: --out is left as it was (absent), the checkpoint is kept beside
    it as OUT.interrupted.pt and named on stderr, and --resume finishes the run from it."""
    import robopercept.learn.nn.train as nn_train

    tr, va = sets
    real = nn_train.train_segmenter

    def interrupted(*args, **kw):
        def stop(stage: str, done: int, total: int) -> None:
            if stage.startswith("train") and done == 3:
                raise KeyboardInterrupt

        return real(*args, **{**kw, "progress": stop})

    out = tmp_path / "t"
    argv = ["train", str(tr.parent), "--val", str(va.parent), "--steps", "6", "--crop", "64x64"]
    argv += ["--batch", "2", "--val-every", "2", "--out", str(out), "--quiet"]
    monkeypatch.setattr(nn_train, "train_segmenter", interrupted)
    assert main(argv) == 1
    kept = tmp_path / "t.interrupted.pt"
    assert not out.exists() and kept.is_file()
    assert str(kept) in capsys.readouterr().err
    assert torch.load(kept, weights_only=False)["step"] == 2
    monkeypatch.setattr(nn_train, "train_segmenter", real)
    assert main([*argv, "--resume"]) == 0
    assert json.loads((out / "metrics.json").read_text())["steps"] == 6 and not kept.exists()


def test_train_report_has_the_exported_models_pr_curves(sets, tmp_path: Path) -> None:
    """The run's report shows the exported model's precision-recall curves, and its metrics'
    small/medium/large APs are COCOeval's on the validation set for that model."""
    from robopercept.eval.coco import evaluate_coco
    from robopercept.pipelines.train import run_train

    tr, va = sets
    run = run_train(tr.parent, out=tmp_path / "r", val=va.parent, steps=4, batch=2,
                    crop=(64, 64), val_every=2, warmup=2)  # fmt: skip
    html = (tmp_path / "r" / "report.html").read_text()
    assert "precision-recall of the exported model" in html
    res = run.result
    results = [
        {"image_id": im["id"], "category_id": 1, "score": float(s), "segmentation": rle_encode(m)}
        for im, (ms, sc) in zip(res.val_gt["images"], res.val_predictions, strict=True)
        for m, s in zip(ms, sc, strict=True)
    ]
    e = evaluate_coco(res.val_gt, results, "segm")
    assert run.metrics["mask_ap_large"] == e.stats["APl"]
    assert run.metrics["mask_ap"] == pytest.approx(e.stats["AP"], abs=1e-12)

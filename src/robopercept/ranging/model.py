"""GP range models: Feature-GP, PCA-GP and LDA-GP on per-column features, optionally followed
by GP smoothing over bearing (GBP): a heteroscedastic GP on (cos, sin) of the bearing whose
per-beam noise variances are the first GP's predictive variances."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sklearn.decomposition import PCA
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

from robopercept.core.errors import InvalidInputError
from robopercept.core.rng import make_rng
from robopercept.learn.gp import GaussianProcessRegressor
from robopercept.ranging.features import edge_features, hsv_columns
from robopercept.types import RangeScan

__all__ = ["RangeModel", "SingleFeatureBaseline"]


@dataclass
class SingleFeatureBaseline:
    """Parametric single-feature model ``range = a / (row - b)`` (the pinhole relation between
    the floor-boundary row and distance) fitted by least squares; ``feature`` indexes
    :func:`edge_features`."""

    feature: int = 0

    def fit(self, feats: np.ndarray, ranges: np.ndarray) -> SingleFeatureBaseline:
        from scipy.optimize import least_squares

        x = feats[:, self.feature]
        ok = np.isfinite(ranges)
        x, r = x[ok], ranges[ok]

        def res(p: np.ndarray) -> np.ndarray:
            return p[0] / np.maximum(x - p[1], 0.5) - r

        b0 = float(np.min(x)) - 5.0
        a0 = float(np.median(r * np.maximum(x - b0, 0.5)))
        self.params_ = least_squares(res, [a0, b0], loss="soft_l1").x
        return self

    def predict(self, feats: np.ndarray) -> np.ndarray:
        a, b = self.params_
        return a / np.maximum(feats[:, self.feature] - b, 0.5)


class RangeModel:
    """``features``: ``feature`` (4-D edge features), ``pca`` (``n_components`` of HSV column
    vectors) or ``lda`` (LDA on ranges discretised into ``n_bins``). ``gbp`` adds the bearing
    GP. Training uses at most ``max_train`` columns (random subset, exact GP)."""

    def __init__(
        self,
        features: str = "feature",
        gbp: bool = False,
        n_components: int = 8,
        n_bins: int = 10,
        max_train: int = 1500,
        kernel: str = "matern52",
        max_range: float = 10.0,
        seed: int = 0,
    ) -> None:
        if features not in ("feature", "pca", "lda"):
            raise InvalidInputError(f"features: expected feature, pca or lda, got {features!r}")
        self.features, self.gbp, self.n_components, self.n_bins = (
            features,
            gbp,
            n_components,
            n_bins,
        )
        self.max_train, self.kernel, self.max_range, self.seed = max_train, kernel, max_range, seed

    def _raw(self, panos: list[np.ndarray]) -> np.ndarray:
        if self.features == "feature":
            return np.concatenate([edge_features(p) for p in panos])
        return np.concatenate([hsv_columns(p) for p in panos])

    def _project(self, raw: np.ndarray) -> np.ndarray:
        if self.features == "feature":
            return (raw - self.mu_) / self.sd_
        return self.reducer_.transform(raw)

    def fit(self, panoramas: list[np.ndarray], ranges: np.ndarray) -> RangeModel:
        """``panoramas``: list of ``(H, W, 3)``; ``ranges``: ``(len, W)`` true ranges (NaN = none)."""
        if len(panoramas) == 0:
            raise InvalidInputError("panoramas: expected at least one training image")
        raw = self._raw(panoramas)
        y = np.asarray(ranges, dtype=np.float64).reshape(-1)
        if len(y) != len(raw):
            raise InvalidInputError(
                f"ranges: expected {len(raw)} values (images x columns), got {len(y)}"
            )
        ok = np.isfinite(y)
        y = np.minimum(y, self.max_range)
        raw, y = raw[ok], y[ok]
        if self.features == "feature":
            self.mu_, self.sd_ = raw.mean(0), raw.std(0) + 1e-9
        elif self.features == "pca":
            self.reducer_ = PCA(self.n_components, random_state=self.seed).fit(raw)
        else:
            edges = np.quantile(y, np.linspace(0, 1, self.n_bins + 1)[1:-1])
            self.reducer_ = LinearDiscriminantAnalysis(
                n_components=min(self.n_components, self.n_bins - 1)
            ).fit(raw, np.digitize(y, edges))
        X = self._project(raw)
        rng = make_rng(self.seed)
        sub = rng.choice(len(X), size=min(self.max_train, len(X)), replace=False)
        self.gp_ = GaussianProcessRegressor(
            self.kernel, length_scale=np.ones(X.shape[1]), n_restarts=1, seed=self.seed
        ).fit(X[sub], y[sub])
        return self

    def predict(self, panorama: np.ndarray, bearing: np.ndarray, stamp: float = 0.0) -> RangeScan:
        """Predicted scan with per-beam variance (latent + observation noise)."""
        X = self._project(self._raw([panorama]))
        mean, var = self.gp_.predict(X, return_var=True)
        var = var + self.gp_.noise_var_
        if self.gbp:
            B = np.column_stack([np.cos(bearing), np.sin(bearing)])
            g = GaussianProcessRegressor(
                "se",
                length_scale=[0.3, 0.3],
                signal_var=float(np.var(mean)) + 1e-6,
                noise_var=1.0,
                n_restarts=0,
                seed=self.seed,
            )
            g.fit(B, mean, noise=var)
            mean, v2 = g.predict(B, return_var=True)
            # the true range scatters around the smooth function by the learnt share of the
            # first GP's variance
            var = v2 + g.noise_var_ * var
        mean = np.clip(mean, 0.0, None)
        return RangeScan(
            bearing, mean, var, stamp=stamp, frame_id="panorama", max_range=self.max_range
        )

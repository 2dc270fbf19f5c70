"""Pixel (patch-mean) colour classifiers with scikit-learn, applied to whole images by lookup.

The course's classical-ML lecture done properly: logistic regression, an RBF SVM, k-NN and
k-means colour quantisation classify each pixel of a Gaussian-blurred image (so the colour is a
patch mean, not one noisy sample) from brightness-normalised colour features. Because the
prediction is a function of the blurred BGR triple alone, the fitted model is evaluated once on
a 64^3 colour lattice (square-root spaced, so dark colours are resolved as finely as bright
ones) and images are classified by table lookup: every model costs the same per pixel.

Labels are integers: 0 background, ``k + 1`` for class ``k``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import check_image

__all__ = ["MODELS", "PixelClassifier", "colour_features", "labelled_pixels"]

#: ``PixelClassifier(model=...)`` choices
MODELS = ("logreg", "svm", "knn", "kmeans")
_BITS = 6
_LEVELS = 1 << _BITS


def colour_features(bgr: np.ndarray) -> np.ndarray:
    """``(N, 3)`` BGR (0..255) -> ``(N, 6)`` features.

    Chromaticity ``r, g, b / (r + g + b)``, log brightness, saturation ``(max - min) / max`` and
    value ``max / 255``.
    """
    c = np.asarray(bgr, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != 3:
        raise InvalidInputError(f"bgr: expected (N, 3) colours, got shape {c.shape}")
    s = c.sum(1, keepdims=True) + 3.0  # +1 per channel: black stays defined
    chroma = (c[:, ::-1] + 1.0) / s
    mx, mn = c.max(1), c.min(1)
    return np.column_stack(
        [chroma, np.log(s[:, 0]) / np.log(768.0), (mx - mn) / (mx + 1.0), mx / 255.0]
    )


def _blurred(image: np.ndarray, ksize: int) -> np.ndarray:
    import cv2

    check_image(image)
    if image.ndim != 3 or image.shape[2] != 3:
        raise InvalidInputError(
            f"image: pixel classification needs a BGR (H, W, 3) image, got shape {image.shape}"
        )
    return cv2.GaussianBlur(image, (ksize, ksize), 0) if ksize > 1 else image


def labelled_pixels(
    images: Sequence[np.ndarray],
    labels: Sequence[np.ndarray],
    ignore: Sequence[np.ndarray] | None = None,
    *,
    per_class: int = 2000,
    background_factor: float = 3.0,
    blur: int = 5,
    erode: int = 1,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Training pixels ``(N, 3)`` BGR of the blurred images and their labels ``(N,)``.

    At most ``per_class`` pixels per class (``background_factor`` times that for label 0),
    drawn uniformly; pixels within ``erode`` px of a label change (mixed colours) and ``ignore``
    pixels are left out.
    """
    import cv2

    if len(images) != len(labels) or not len(images):
        raise InvalidInputError(
            f"images and labels: expected equal non-empty lists, got {len(images)} and {len(labels)}"
        )
    xs, ys = [], []
    for i, (img, lab) in enumerate(zip(images, labels, strict=True)):
        lab = np.asarray(lab)
        if lab.shape != img.shape[:2]:
            raise InvalidInputError(f"labels[{i}]: expected shape {img.shape[:2]}, got {lab.shape}")
        keep = np.ones(lab.shape, bool)
        if erode > 0:
            k = np.ones((2 * erode + 1,) * 2, np.uint8)
            lab16 = lab.astype(np.uint16)
            keep = cv2.dilate(lab16, k) == cv2.erode(lab16, k)
        if ignore is not None:
            keep &= ~np.asarray(ignore[i], bool)
        xs.append(_blurred(img, blur)[keep])
        ys.append(lab[keep].astype(np.int64))
    x, y = np.concatenate(xs), np.concatenate(ys)
    rng = np.random.default_rng(seed)
    pick = []
    for c in np.unique(y):
        idx = np.flatnonzero(y == c)
        cap = int(per_class * (background_factor if c == 0 else 1.0))
        pick.append(idx if len(idx) <= cap else rng.choice(idx, cap, replace=False))
    sel = np.concatenate(pick)
    return x[sel], y[sel]


def _quantise_table() -> tuple[np.ndarray, np.ndarray]:
    """0..255 -> lattice index (square-root spacing) and each lattice level's colour value."""
    v = np.arange(256)
    q = np.minimum((np.sqrt(v / 256.0) * _LEVELS).astype(np.int64), _LEVELS - 1)
    centre = ((np.arange(_LEVELS) + 0.5) / _LEVELS) ** 2 * 256.0
    return q, centre


class PixelClassifier:
    """Colour classifier of blurred pixels: ``model`` one of :data:`MODELS`.

    Parameters
    ----------
    model : {"logreg", "svm", "knn", "kmeans"}
        Multinomial logistic regression; RBF SVM (``C``); k-NN (``k`` neighbours, distance
        weighted); k-means colour quantisation (``clusters`` centres, each labelled by the
        majority of its training pixels).
    blur : int
        Odd Gaussian kernel (px) applied before classification (1 = none).
    """

    def __init__(
        self,
        model: str = "logreg",
        *,
        blur: int = 5,
        C: float = 10.0,
        k: int = 7,
        clusters: int = 64,
        seed: int = 0,
    ) -> None:
        if model not in MODELS:
            raise InvalidInputError(f"model: expected one of {', '.join(MODELS)}, got {model!r}")
        if blur < 1 or blur % 2 == 0:
            raise InvalidInputError(f"blur: expected an odd kernel size >= 1, got {blur}")
        self.model, self.blur, self.C, self.k, self.clusters, self.seed = (
            model,
            int(blur),
            float(C),
            int(k),
            int(clusters),
            int(seed),
        )
        self.lut_: np.ndarray | None = None
        self.estimator_ = None
        self.n_labels_ = 0

    def _make(self):
        from sklearn.linear_model import LogisticRegression
        from sklearn.neighbors import KNeighborsClassifier
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler
        from sklearn.svm import SVC

        if self.model == "logreg":
            est = LogisticRegression(C=self.C, max_iter=2000)
        elif self.model == "svm":
            est = SVC(C=self.C, kernel="rbf", gamma="scale")
        else:
            est = KNeighborsClassifier(n_neighbors=self.k, weights="distance")
        return make_pipeline(StandardScaler(), est)

    def fit(self, pixels: np.ndarray, labels: np.ndarray) -> PixelClassifier:
        """Fit on blurred training pixels and build the lookup table.

        ``pixels (N, 3)`` BGR as :func:`labelled_pixels` gives them, ``labels (N,)`` integers.

        Returns self.
        """
        x = np.asarray(pixels)
        y = np.asarray(labels)
        if x.ndim != 2 or x.shape[1] != 3 or len(x) != len(y) or not len(x):
            raise InvalidInputError(
                f"pixels/labels: expected (N, 3) colours and (N,) labels, got {x.shape} and {y.shape}"
            )
        if y.dtype.kind not in "iu" or y.min() < 0 or y.max() > 254:
            raise InvalidInputError("labels: expected integers 0..254 (0 = background)")
        if len(np.unique(y)) < 2:
            raise InvalidInputError("labels: need at least two classes to fit a classifier")
        f = colour_features(x)
        if self.model == "kmeans":
            from sklearn.cluster import KMeans
            from sklearn.preprocessing import StandardScaler

            scaler = StandardScaler().fit(f)
            km = KMeans(self.clusters, n_init=4, random_state=self.seed).fit(scaler.transform(f))
            votes = np.zeros((self.clusters, int(y.max()) + 1))
            np.add.at(votes, (km.labels_, y), 1.0)
            self.estimator_ = (scaler, km, votes.argmax(1))
        else:
            self.estimator_ = self._make().fit(f, y)
        self.n_labels_ = int(y.max()) + 1
        q, centre = _quantise_table()
        bb, gg, rr = np.meshgrid(centre, centre, centre, indexing="ij")
        lattice = np.column_stack([bb.ravel(), gg.ravel(), rr.ravel()])
        self.lut_ = self._predict_features(colour_features(lattice)).astype(np.uint8)
        self._q = q
        return self

    def _predict_features(self, f: np.ndarray) -> np.ndarray:
        if self.model == "kmeans":
            scaler, km, cls = self.estimator_
            return cls[km.predict(scaler.transform(f))]
        return self.estimator_.predict(f)

    def _check(self) -> None:
        if self.lut_ is None:
            raise InvalidInputError("PixelClassifier: call fit first")

    def predict_pixels(self, pixels: np.ndarray) -> np.ndarray:
        """Labels ``(N,)`` of already-blurred ``(N, 3)`` BGR pixels by the model (no table)."""
        self._check()
        return np.asarray(self._predict_features(colour_features(pixels)), np.int64)

    def predict_image(self, image: np.ndarray) -> np.ndarray:
        """``(H, W)`` uint8 label map of a BGR image (blurred, then looked up)."""
        self._check()
        b = _blurred(image, self.blur)
        q = self._q[b]
        return self.lut_[(q[..., 0] << (2 * _BITS)) | (q[..., 1] << _BITS) | q[..., 2]]

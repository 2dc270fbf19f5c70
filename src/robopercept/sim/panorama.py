"""Panoramic camera (360° columns, pinhole rows) and the omnidirectional donut image derived from it.

Column ``c`` looks along bearing ``pi - (c + 0.5) 2 pi / W`` (forward in the middle, left on the
left). Row ``r`` looks at elevation ``atan((cy - r) / f)`` with ``f = (H / 2) / tan(vfov / 2)``:
the pinhole vertical projection. Every pixel is shaded by the nearest surface its ray meets
(walls, furniture sides and tops, landmark cylinders, floor, ceiling), with texture, room
lighting, distance attenuation and sensor noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import as_array
from robopercept.sim.raycast import cast_rays, ray_hits
from robopercept.sim.scene2d import ObstacleTable
from robopercept.sim.textures import shade, texture
from robopercept.sim.world import World
from robopercept.types import RangeScan

__all__ = ["MirrorModel", "PanoramaView", "PanoramicCamera"]


@dataclass(frozen=True)
class PanoramaView:
    image: np.ndarray  # (H, W, 3) uint8 BGR
    depth: np.ndarray  # (H, W) horizontal distance m to the surface seen by each pixel
    true_range: RangeScan  # per column, nearest obstacle at ``range_height``


@dataclass(frozen=True)
class PanoramicCamera:
    """``width`` columns over 360°, ``height`` rows over ``vfov`` rad, mounted ``mount_height`` m
    above the floor; ``range_height`` is the height of the plane in which the true range is taken."""

    width: int = 360
    height: int = 160
    vfov: float = np.deg2rad(80.0)
    mount_height: float = 1.0
    range_height: float = 0.3
    noise_std: float = 2.0

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise InvalidInputError(
                f"PanoramicCamera: expected width, height >= 1, got {self.width}x{self.height}"
            )
        if not 0 < self.vfov < np.pi:
            raise InvalidInputError(
                f"PanoramicCamera.vfov: expected 0 < vfov < pi rad, got {self.vfov}"
            )
        if not self.mount_height > 0:
            raise InvalidInputError(
                f"PanoramicCamera.mount_height: expected > 0 m, got {self.mount_height}"
            )

    @property
    def focal(self) -> float:
        return (self.height / 2) / np.tan(self.vfov / 2)

    @property
    def cy(self) -> float:
        return self.height / 2 - 0.5

    @cached_property
    def bearings(self) -> np.ndarray:
        """Column bearings ``(W,)`` rad in the robot frame."""
        return np.pi - (np.arange(self.width) + 0.5) * (2 * np.pi / self.width)

    @cached_property
    def tan_elevation(self) -> np.ndarray:
        """``tan`` of the elevation of each row ``(H,)``."""
        return (self.cy - np.arange(self.height)) / self.focal

    @cached_property
    def _pixel_rc(self) -> tuple[np.ndarray, np.ndarray]:
        r, c = np.divmod(np.arange(self.height * self.width), self.width)
        return r, c

    def row_of_tan(self, tan_phi: np.ndarray) -> np.ndarray:
        """Fractional row of elevation tangents (inverse of :attr:`tan_elevation`)."""
        return self.cy - self.focal * np.asarray(tan_phi)

    def render(
        self,
        world: World,
        pose: np.ndarray,
        rng: np.random.Generator | None = None,
        table: ObstacleTable | None = None,
        stamp: float = 0.0,
    ) -> PanoramaView:
        """Render the panorama seen from robot ``pose (3,)`` = ``x y theta``."""
        p = as_array(pose, "pose", shape=(3,))
        tab = ObstacleTable.from_world(world) if table is None else table
        W, H, h = self.width, self.height, self.mount_height
        f, cy = self.focal, self.cy
        ang = p[2] + self.bearings
        tphi = self.tan_elevation
        depth = np.full(H * W, np.inf)

        bi, oi, t, u = ray_hits(p[:2], ang, tab.segments, tab.circles)
        # vertical surfaces: a hit covers the rows whose ray height at distance t lies in [z0, z1]
        r_top = np.ceil(cy - f * (tab.z1[oi] - h) / t).astype(np.int64)
        r_bot = np.floor(cy - f * (tab.z0[oi] - h) / t).astype(np.int64)
        r_top, r_bot = np.clip(r_top, 0, H), np.clip(r_bot, -1, H - 1)
        cnt = np.maximum(r_bot - r_top + 1, 0)
        rep = np.repeat(np.arange(len(t)), cnt)
        rows = np.repeat(r_top, cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        pix = rows * W + bi[rep]
        pix_t = t[rep]
        pix_src = rep  # >= 0: hit index; tops are encoded below as -(k + 1)

        # horizontal tops of boxes lower than the camera: rays that enter above z1 and leave below it
        top_pix, top_t, top_box = self._box_tops(tab, bi, oi, t, tphi)
        pix = np.concatenate([pix, top_pix])
        pix_t = np.concatenate([pix_t, top_t])
        pix_src = np.concatenate([pix_src, -(top_box + 1)])
        np.minimum.at(depth, pix, pix_t)
        win = pix_t == depth[pix]
        owner = np.full(H * W, np.iinfo(np.int64).min, dtype=np.int64)
        owner[pix[win]] = pix_src[win]

        img = np.zeros((H * W, 3))
        r_all, c_all = self._pixel_rc
        cos_a, sin_a = np.cos(ang), np.sin(ang)
        # vertical surfaces
        m = owner >= 0
        k = owner[m]
        ob = oi[k]
        dist = depth[m]
        zz = h + dist * tphi[r_all[m]]
        along = tab.u0[ob] + np.where(
            ob < len(tab.segments), u[k] * tab.length[ob], u[k] * tab.length[ob]
        )
        bright = np.empty(len(ob))
        for ti, name in enumerate(tab.texture_names):
            sel = tab.texture[ob] == ti
            if sel.any():
                bright[sel] = texture(name, along[sel], zz[sel], tab.scale[ob[sel]])
        hx, hy = p[0] + dist * cos_a[c_all[m]], p[1] + dist * sin_a[c_all[m]]
        img[m] = (
            tab.color[ob]
            * (bright * world.light_level(np.stack([hx, hy], 1)) * shade(dist))[:, None]
        )
        # box tops
        m = (owner < 0) & (owner > np.iinfo(np.int64).min)
        if m.any():
            bidx = -owner[m] - 1
            dist = depth[m]
            hx, hy = p[0] + dist * cos_a[c_all[m]], p[1] + dist * sin_a[c_all[m]]
            for i in np.unique(bidx):
                sel = bidx == i
                b = world.boxes[int(i)]
                br = texture(b.surface.texture, hx[sel], hy[sel], b.surface.scale) * 1.1
                img[np.flatnonzero(m)[sel]] = (
                    b.surface.color
                    * (br * world.light_level(np.stack([hx[sel], hy[sel]], 1)) * shade(dist[sel]))[
                        :, None
                    ]
                )
        # floor and ceiling where no surface was hit
        free = ~np.isfinite(depth)
        tp = tphi[r_all[free]]
        down = tp < 0
        with np.errstate(divide="ignore"):
            dist = np.where(down, h / -tp, (world.ceiling_height - h) / np.maximum(tp, 1e-12))
        cf = c_all[free]
        hx, hy = p[0] + dist * cos_a[cf], p[1] + dist * sin_a[cf]
        lvl = world.light_level(np.stack([hx, hy], 1)) * shade(dist)
        fl = world.floor
        ce = world.ceiling
        fb = texture(fl.texture, hx, hy, fl.scale)
        cb = texture(ce.texture, hx, hy, ce.scale)
        col = np.where(down[:, None], fl.color * fb[:, None], ce.color * cb[:, None])
        img[free] = col * lvl[:, None]
        depth[free] = dist

        if rng is not None and self.noise_std > 0:
            img += rng.normal(0.0, self.noise_std, img.shape)
        np.rint(img, out=img)
        np.clip(img, 0, 255, out=img)
        image = cv2.cvtColor(img.astype(np.uint8).reshape(H, W, 3), cv2.COLOR_RGB2BGR)
        bseg, bcirc, _ = tab.blocking(self.range_height)
        rng_true, _ = cast_rays(p[:2], ang, bseg, circles=bcirc)
        scan = RangeScan(self.bearings, rng_true, np.zeros(W), stamp=stamp, frame_id="panorama")
        return PanoramaView(image, depth.reshape(H, W), scan)

    def _box_tops(
        self, tab: ObstacleTable, bi: np.ndarray, oi: np.ndarray, t: np.ndarray, tphi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        h, W, H = self.mount_height, self.width, self.height
        boxed = tab.box[oi] >= 0
        if not boxed.any():
            z = np.zeros(0, dtype=np.int64)
            return z, np.zeros(0), z
        b_beam, b_box, b_t = bi[boxed], tab.box[oi[boxed]], t[boxed]
        key = b_beam * (tab.box.max() + 1) + b_box
        order = np.argsort(key, kind="stable")
        key, b_t = key[order], b_t[order]
        starts = np.flatnonzero(np.concatenate([[True], key[1:] != key[:-1]]))
        t_in = np.minimum.reduceat(b_t, starts)
        t_out = np.maximum.reduceat(b_t, starts)
        beam = b_beam[order][starts]
        box = b_box[order][starts]
        ztop = tab.z1[oi[boxed]][order][starts]
        ok = (t_out > t_in) & (ztop < h)
        beam, box, t_in, t_out, ztop = beam[ok], box[ok], t_in[ok], t_out[ok], ztop[ok]
        r0 = np.clip(np.ceil(self.row_of_tan((ztop - h) / t_out)).astype(np.int64), 0, H)
        r1 = np.clip(np.floor(self.row_of_tan((ztop - h) / t_in)).astype(np.int64), -1, H - 1)
        cnt = np.maximum(r1 - r0 + 1, 0)
        rep = np.repeat(np.arange(len(beam)), cnt)
        rows = np.repeat(r0, cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        tp = tphi[rows]
        dist = (ztop[rep] - h) / np.minimum(tp, -1e-12)
        return rows * W + beam[rep], dist, box[rep]


@dataclass(frozen=True)
class MirrorModel:
    """Equiangular catadioptric mirror: elevation maps linearly to the radius between
    ``inner_radius`` (lowest elevation of the panorama) and ``outer_radius`` (highest), bearing to
    the polar angle with forward pointing up in the image."""

    size: int = 480
    inner_radius: float = 40.0
    outer_radius: float = 230.0

    @property
    def center(self) -> tuple[float, float]:
        c = (self.size - 1) / 2
        return c, c

    def donut(self, pano: np.ndarray, camera: PanoramicCamera) -> np.ndarray:
        """Omnidirectional ``(size, size, 3)`` image from a panorama, black outside the ring."""
        import cv2

        if pano.shape[:2] != (camera.height, camera.width):
            raise InvalidInputError(
                f"pano: expected {camera.height}x{camera.width} rows x columns, got {pano.shape[:2]}"
            )
        mx, my = self.maps(camera)
        # one wrapped column on each side so interpolation across bearing +-pi has no seam
        padded = np.concatenate([pano[:, -1:], pano, pano[:, :1]], axis=1)
        return cv2.remap(
            padded, mx + 1.0, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0
        )

    def maps(self, camera: PanoramicCamera) -> tuple[np.ndarray, np.ndarray]:
        """``cv2.remap`` tables: donut pixel -> panorama (column, row)."""
        cu, cv = self.center
        v, u = np.mgrid[0 : self.size, 0 : self.size].astype(np.float64)
        du, dv = u - cu, cv - v
        rad = np.hypot(du, dv)
        bearing = np.arctan2(dv, du) - np.pi / 2
        col = np.mod((np.pi - bearing) / (2 * np.pi) * camera.width - 0.5, camera.width)
        phi_min, phi_max = -camera.vfov / 2, camera.vfov / 2
        frac = (rad - self.inner_radius) / (self.outer_radius - self.inner_radius)
        phi = phi_min + frac * (phi_max - phi_min)
        row = camera.row_of_tan(np.tan(phi))
        outside = (frac < 0) | (frac > 1)
        row[outside] = -10.0
        return col.astype(np.float32), row.astype(np.float32)

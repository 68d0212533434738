"""Monocular two-frame initialisation (ORB-SLAM's Initializer, re-derived, not copied).

A reference frame is kept while its features can be followed into later frames (through flow,
or by descriptor search around their last position without it). Once enough correspondences
exist, a homography and an essential matrix are fitted by RANSAC and scored by their
symmetric transfer errors; R_H = S_H / (S_H + S_F) picks the model. Each pose the model
admits is checked by triangulation (points in front of both cameras, reprojection within
bound, enough parallax); the winner must be unambiguous.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from gr_jax.geometry.poses_np import rotation_angle
from gr_jax.slam.config import SlamConfig
from gr_jax.slam.frontend import Features, flow_associate
from gr_jax.slam.matching import search_window
from gr_jax.slam.triangulation import checked_points

CHI2_1DOF = 3.841
CHI2_2DOF = 5.991


def _se3(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, np.ravel(t)
    return T


def score_homography(H: np.ndarray, x1: np.ndarray, x2: np.ndarray, sigma: float
                     ) -> tuple[float, np.ndarray]:
    """(score, inlier [N]) of H (x2 ~ H x1) from transfer errors in both images."""
    inv = 1.0 / sigma ** 2

    def transfer(M, a, b):
        h = np.concatenate([a, np.ones((len(a), 1))], 1) @ M.T
        with np.errstate(divide="ignore", invalid="ignore"):
            p = h[:, :2] / h[:, 2:]
        return np.nan_to_num(np.sum((p - b) ** 2, 1) * inv, nan=1e9, posinf=1e9)

    e21, e12 = transfer(H, x1, x2), transfer(np.linalg.inv(H), x2, x1)
    ok = (e21 < CHI2_2DOF) & (e12 < CHI2_2DOF)
    score = np.where(e21 < CHI2_2DOF, CHI2_2DOF - e21, 0) + np.where(e12 < CHI2_2DOF,
                                                                       CHI2_2DOF - e12, 0)
    return float(np.sum(np.where(ok, score, 0))), ok


def score_fundamental(F: np.ndarray, x1: np.ndarray, x2: np.ndarray, sigma: float
                      ) -> tuple[float, np.ndarray]:
    """(score, inlier [N]) of F (x2^T F x1 = 0) from point-to-epipolar-line distances; scored
    against the 2-dof threshold as ORB-SLAM does, so it compares with the homography's."""
    inv = 1.0 / sigma ** 2
    h1 = np.concatenate([x1, np.ones((len(x1), 1))], 1)
    h2 = np.concatenate([x2, np.ones((len(x2), 1))], 1)
    l2, l1 = h1 @ F.T, h2 @ F
    num = np.sum(h2 * l2, 1) ** 2
    e2 = num / np.maximum(l2[:, 0] ** 2 + l2[:, 1] ** 2, 1e-12) * inv
    e1 = num / np.maximum(l1[:, 0] ** 2 + l1[:, 1] ** 2, 1e-12) * inv
    ok = (e1 < CHI2_1DOF) & (e2 < CHI2_1DOF)
    score = np.where(e1 < CHI2_1DOF, CHI2_2DOF - e1, 0) + np.where(e2 < CHI2_1DOF,
                                                                     CHI2_2DOF - e2, 0)
    return float(np.sum(np.where(ok, score, 0))), ok


@dataclasses.dataclass
class TwoViewResult:
    """T_21 [4, 4] (reference camera -> current camera), points [N, 3] in the reference
    camera, good [N] (the matches that triangulated), model ("H" or "E")."""

    T_21: np.ndarray
    points: np.ndarray
    good: np.ndarray
    model: str
    fallback: bool = False  # E, taken because the homography's poses were ambiguous


def _best_motion(candidates, K, x1, x2, inlier, cfg: SlamConfig, ambiguity: float,
                 why: list | None = None) -> TwoViewResult | None:
    """The candidate (R, t) with most good triangulations, if no other comes within
    `ambiguity` of its count and it has parallax; else None, with the reason appended to
    `why`."""
    n_in = int(inlier.sum())
    scored = []
    for R, t in candidates:
        T2 = _se3(R, t / max(np.linalg.norm(t), 1e-12))
        X, good, cos = checked_points(np.eye(4), T2, K, x1, x2, 4.0, cfg.init_sigma ** 2,
                                      cfg.init_sigma ** 2)
        front = good & inlier
        good = front & (cos < 0.99998)  # near-zero parallax gives no depth
        # ORB-SLAM's parallax: the 50th largest angle of the good points
        par = np.sort(np.degrees(np.arccos(np.clip(cos[good], -1, 1))))[::-1]
        parallax = par[min(50, par.size - 1)] if par.size else 0.0
        scored.append((int(front.sum()), parallax, T2, X, good))
    scored.sort(key=lambda s: -s[0])
    n, parallax, T2, X, good = scored[0]
    second = scored[1][0] if len(scored) > 1 else 0
    if n < max(int(0.9 * n_in), cfg.init_min_triangulated) or second > ambiguity * n \
            or parallax < cfg.init_min_parallax_deg or good.sum() < cfg.init_min_triangulated:
        if why is not None:
            why.append("two of its motions fit about as well (ambiguous)"
                       if second > ambiguity * n else
                       f"parallax {parallax:.1f} deg < {cfg.init_min_parallax_deg:g}"
                       if parallax < cfg.init_min_parallax_deg else
                       f"{n} of {n_in} inliers triangulate in front of both cameras, "
                       f"{int(good.sum())} with parallax (90 % and "
                       f"{cfg.init_min_triangulated} needed)")
        return None
    return TwoViewResult(T2, X, good, "")


def reconstruct(x1: np.ndarray, x2: np.ndarray, K: np.ndarray, cfg: SlamConfig,
                why: list | None = None) -> TwoViewResult | None:
    """Relative motion and points from pixel correspondences x1 -> x2 [N, 2], or None (the
    reason appended to `why`). Without cfg.init_e_fallback, no E where the homography was
    picked and its poses are ambiguous."""
    why = [] if why is None else why
    if len(x1) < 8:
        why.append(f"{len(x1)} matches")
        return None
    # USAC_ACCURATE (local optimisation on the inliers) is ~50x more accurate than RANSAC here
    H, _ = cv2.findHomography(x1, x2, cv2.USAC_ACCURATE, np.sqrt(CHI2_2DOF) * cfg.init_sigma,
                              maxIters=200, confidence=0.999)
    E, _ = cv2.findEssentialMat(x1, x2, K, cv2.USAC_ACCURATE, 0.999, np.sqrt(CHI2_1DOF) *
                                cfg.init_sigma)
    sH, inH = (0.0, None) if H is None else score_homography(H, x1, x2, cfg.init_sigma)
    best, model = None, ""
    if E is not None and E.shape == (3, 3):
        Kinv = np.linalg.inv(K)
        sF, inF = score_fundamental(Kinv.T @ E @ Kinv, x1, x2, cfg.init_sigma)
    else:
        sF, inF = 0.0, None
    if sH + sF <= 0:
        why.append("no homography or essential matrix fits")
        return None
    # the model the scores pick first; the other one when its poses are ambiguous (a planar
    # view's two homography decompositions often both pass the cheirality test)
    tries = [("H", inH), ("E", inF)]
    if sH / (sH + sF) <= cfg.init_homography_ratio:
        tries.reverse()
    elif not cfg.init_e_fallback:
        tries = tries[:1]
    for k, (model, inliers) in enumerate(tries):
        if inliers is None:
            continue
        tried: list = []
        if model == "H":
            _, Rs, ts, _ = cv2.decomposeHomographyMat(H, K)
            best = _best_motion(list(zip(Rs, ts, strict=True)), K, x1, x2, inliers, cfg, 0.75,
                                tried)
        else:
            R1, R2, t = cv2.decomposeEssentialMat(E)
            best = _best_motion([(R1, t), (R1, -t), (R2, t), (R2, -t)], K, x1, x2, inliers,
                                cfg, 0.7, tried)
        if best is None:
            planar = " (a near-planar view; the essential matrix is not tried, as in ORB-SLAM)" \
                if model == "H" and len(tries) == 1 else ""
            why.append(f"{'homography' if model == 'H' else 'essential matrix'}: "
                       f"{', '.join(tried)}{planar}")
        if best is not None:
            best.model = model
            # E after the homography was tried and found ambiguous
            best.fallback = model == "E" and k == 1 and tries[0][1] is not None
            break
    return best


def unit_rays(x: np.ndarray, K: np.ndarray) -> np.ndarray:
    """[N, 3] unit rays of pixels x [N, 2] of a camera K."""
    b = np.concatenate([x, np.ones((len(x), 1))], 1) @ np.linalg.inv(K).T
    return b / np.linalg.norm(b, axis=1, keepdims=True)


def rotation_from_rays(r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """R [3, 3] that best turns unit rays r1 into r2 [N, 3] (Kabsch): R @ r1 ~ r2."""
    U, _, Vt = np.linalg.svd(r2.T @ r1)
    return U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt


def rotation_only(x1: np.ndarray, x2: np.ndarray, K: np.ndarray) -> np.ndarray:
    """R [3, 3] that best turns the rays of pixels x1 into those of x2 [N, 2] (a camera that
    only rotates; Kabsch on unit rays): R @ ray1 ~ ray2."""
    return rotation_from_rays(unit_rays(x1, K), unit_rays(x2, K))


class Initializer:
    """Follows a reference frame's features until two-view reconstruction succeeds."""

    def __init__(self, K: np.ndarray, cfg: SlamConfig):
        self.K, self.cfg = K, cfg
        self.ref: Features | None = None
        self.ref_index = -1
        self.ref_timestamp = 0.0
        self.frames = 0
        self.last_uv: np.ndarray | None = None  # [R, 2] where each reference feature was last
        self.alive: np.ndarray | None = None  # [R] still followed
        # frames between the reference and now: (index, timestamp, uv [R, 2], followed [R]),
        # so the frames waited through can be posed once the map exists
        self.history: list[tuple[int, float, np.ndarray, np.ndarray]] = []
        self.tried = 0  # frames since this initialisation attempt began (across references)
        # the last reconstruction awaiting confirmation: (kind, direction of travel, rotation,
        # (positions, followed) of the reference features then, or None)
        self._confirm: tuple | None = None
        self.last_reason = "no frame tried"  # why the latest frame did not initialise

    def restart(self) -> None:
        """Forget the reference and the frames tried: a new attempt (a new map) begins."""
        self.ref, self.history, self.tried = None, [], 0
        self._confirm = None

    def min_parallax(self) -> float:
        """Degrees of parallax a reconstruction needs now: init_min_parallax_deg, relaxed to
        init_fallback_parallax_deg once init_relax_frames frames passed without success (a
        slow camera, or plain matching that cannot follow a reference long enough)."""
        if self.tried >= self.cfg.init_relax_frames:
            return min(self.cfg.init_fallback_parallax_deg, self.cfg.init_min_parallax_deg)
        return self.cfg.init_min_parallax_deg

    def followed_ratio(self) -> float:
        """The fraction of the reference's features still followed."""
        return float(self.alive.mean()) if self.ref is not None and len(self.alive) else 0.0

    def reset(self, features: Features, index: int, timestamp: float) -> None:
        """Take `features` (a frame's detected keypoints) as the new reference, if enough."""
        if len(features) >= self.cfg.init_min_features:
            self.ref = Features(features.uv.copy(), features.octave.copy(),
                                features.desc.copy())
            self.ref_index, self.ref_timestamp, self.frames = index, timestamp, 0
            self.last_uv, self.alive = self.ref.uv.copy(), np.ones(len(features), bool)
        else:
            self.ref = None
        self.history = []
        self._confirm = None

    def moved_px(self) -> float:
        """Median image motion (px) of the live reference features since the reference."""
        if self.ref is None or not self.alive.any():
            return np.inf
        return float(np.median(np.linalg.norm(self.last_uv[self.alive] - self.ref.uv[self.alive],
                                              axis=1)))

    def follow(self, cur: Features, flow) -> np.ndarray:
        """[R] index into cur of each reference feature (-1: lost); updates last positions."""
        R = len(self.ref)
        m = np.full(R, -1, np.int64)
        a = np.flatnonzero(self.alive)
        if flow is not None:
            assoc = flow_associate(self.last_uv[a], self.ref.desc[a], self.ref.octave[a],
                                   flow[0], flow[1], cur, self.cfg, carry=self.cfg.init_carry,
                                   images=flow[2])
            m[a] = np.where(assoc.valid, assoc.cur, -1)
        else:
            # ORB-SLAM's search for initialisation: a wide window, a strict threshold
            m[a] = search_window(self.last_uv[a], self.ref.desc[a], np.full(a.size, 100.0),
                                 cur.uv, cur.desc, 50, self.cfg.match_ratio)
        self.alive = m >= 0
        self.last_uv[self.alive] = cur.uv[m[self.alive]]
        return m

    def confirmed(self, res: TwoViewResult) -> bool:
        """Whether to take a reconstruction. A homography's (init_h_confirm_deg) and an E taken
        because the homography's poses were ambiguous (init_fallback_confirm_deg) need the
        previous reconstruction of the same kind from this reference to agree: the same
        direction of travel within that many degrees, and a rotation between the two that is
        the one the frames' own matches show (a rotation-only fit between them, within
        init_confirm_rotation_deg); others are taken at once. A small baseline's homography
        can decompose into a wrong motion that drifts from frame to frame (seen: 86-127 deg
        off, 6-9 deg of rotation where the camera turned 1 deg, 2.4 deg more the next frame
        where it turned 0.2); a near-planar view's fallback E can be its planar twin (seen:
        111 deg off)."""
        limit = self.cfg.init_fallback_confirm_deg if res.fallback else \
            self.cfg.init_h_confirm_deg if res.model == "H" else 0.0
        if limit <= 0:
            return True
        t = res.T_21[:3, 3] / max(np.linalg.norm(res.T_21[:3, 3]), 1e-12)
        kind = (res.model, res.fallback)
        uv = None if self.last_uv is None else (self.last_uv.copy(), self.alive.copy())
        prev, self._confirm = self._confirm, (kind, t, res.T_21[:3, :3].copy(), uv)
        if prev is None or prev[0] != kind or \
                np.degrees(np.arccos(np.clip(t @ prev[1], -1, 1))) > limit:
            return False
        if uv is None or prev[3] is None:  # no matches to check the rotation with
            return True
        both = prev[3][1] & uv[1]
        if both.sum() < 8:
            return False
        seen = rotation_only(prev[3][0][both], uv[0][both], self.K)
        step = res.T_21[:3, :3] @ prev[2].T
        return np.degrees(rotation_angle(step @ seen.T)) <= self.cfg.init_confirm_rotation_deg

    def step(self, cur: Features, index: int, timestamp: float, flow
             ) -> tuple[TwoViewResult, np.ndarray] | None:
        """(reconstruction, matches [R] into cur) once initialisation succeeds, else None;
        carried flow features are appended to cur."""
        detected = Features(cur.uv.copy(), cur.octave.copy(), cur.desc.copy())
        self.tried += 1
        if self.ref is None:
            self.reset(detected, index, timestamp)
            self.last_reason = "a reference frame was taken" if self.ref is not None else \
                f"{len(detected)} features, {self.cfg.init_min_features} needed"
            return None
        m = self.follow(cur, flow)
        static = self.moved_px() <= self.cfg.init_static_px
        if static:
            # the camera has not moved: the frame does not count towards init_max_frames or
            # init_relax_frames, and the reference is kept so the frames are posed later
            self.tried -= 1
        else:
            self.frames += 1
        n = int((m >= 0).sum())
        leaving = not static and self.followed_ratio() < self.cfg.init_reset_followed_ratio
        if n < self.cfg.init_min_matches or self.frames > self.cfg.init_max_frames or leaving:
            self.last_reason = (f"{n} features followed from the reference, "
                                f"{self.cfg.init_min_matches} needed: a new reference"
                                if n < self.cfg.init_min_matches else
                                f"{n} of the reference's {len(self.ref)} features followed: "
                                "a new reference" if leaving else
                                f"{self.cfg.init_max_frames} frames without success: a new "
                                "reference")
            self.reset(detected, index, timestamp)
            return None
        self.history.append((index, timestamp, self.last_uv.copy(), self.alive.copy()))
        if static:
            self.last_reason = "the camera has not moved since the reference"
            return None  # nothing to reconstruct without motion
        ok = np.flatnonzero(m >= 0)
        cfg = self.cfg
        if self.min_parallax() != cfg.init_min_parallax_deg:
            cfg = dataclasses.replace(cfg, init_min_parallax_deg=self.min_parallax())
        why: list = []
        res = reconstruct(self.ref.uv[ok].astype(np.float64), cur.uv[m[ok]].astype(np.float64),
                          self.K, cfg, why)
        if res is None:
            self.last_reason = "; ".join(why) or "no reconstruction"
            return None
        if not self.confirmed(res):
            self.last_reason = (f"{'an essential matrix' if res.fallback else 'a homography'} "
                                "waits for the next frame to confirm its motion")
            return None
        self.last_reason = ""
        good = np.full(len(self.ref), False)
        good[ok[res.good]] = True
        pts = np.zeros((len(self.ref), 3))
        pts[ok] = res.points
        return TwoViewResult(res.T_21, pts, good, res.model, res.fallback), m

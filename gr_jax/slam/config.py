"""SLAM settings (a frozen dataclass: `Config.slam`); ORB-SLAM's values where it has one."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class SlamConfig:
    """Front-end, tracking, initialisation and local-mapping settings (paper Sec. 3.1)."""

    # front-end
    flow_prior: bool = True  # False: the ablation's BaseSystem (descriptors + constant velocity)
    flow: str = "dis"
    flow_preset: str = "medium"
    flow_fb_max_error: float = 1.0  # px, forward-backward check
    flow_radius: float = 1.0  # px around p + F(p) searched for an existing keypoint
    flow_pose_fraction: float = 0.1  # N_f / N_t: associations that feed the initial pose
    # patch correlation a carried feature (and a loose flow track) needs. 0.9 removed val/fast's
    # scale collapse (1.246 -> 0.180 m) but raised the panel's geometric mean 0.069 -> 0.075
    # (val/handheld 0.030 -> 0.185, val/lowtex 0.058 -> 0.231, a room tracked 0.61); 0.85: 0.109
    # (experiments/results/slam_panel_s10.md)
    carry_min_zncc: float = 0.8
    n_features: int = 1000  # N_t
    scale_factor: float = 1.2
    n_levels: int = 8
    fast_threshold: int = 7
    grid_cell: int = 32  # px; features are spread over cells of this size
    # matching (Hamming distances of 256-bit ORB descriptors)
    match_threshold: int = 100  # ORB-SLAM TH_HIGH
    match_ratio: float = 0.9  # best / second best inside a window
    motion_radius: float = 15.0  # px window of the constant-velocity search (x scale^octave)
    local_radius: float = 4.0  # px window of the local-map search (x scale^octave)
    # tracking
    chi2_threshold: float = 5.991  # 95 % for 2 dof
    min_tracked: int = 30  # inliers a pose needs (backfill, the frames waited through at init)
    # with the flow prior, a tracked frame (inliers after local-map tracking, or after
    # relocalisation) is lost below lost_min_tracked inliers AND below lost_min_ratio of its
    # reference keyframe's points: a sudden fall, not the few points a low-texture view always
    # tracks. Plain matching loses below min_tracked (ORB-SLAM's 30) alone; below min_tracked
    # is lost in any case. Flow keeps carried features tied where detections fail, so a map
    # running out of view goes on from a thinning set of points whose drifting pose seeds the
    # next keyframe's: val/fast's 150 deg/s turn fell to 108 of the reference's 1135 points and
    # the map took a 35 % smaller scale (ATE 1.246 m at 30 alone; 0.263 with the gate).
    # lost_min_tracked 150 alone (session 11) also lost low-texture views tracking 100-160
    # points for good: tracked 0.85 / 0.89 on test lowtex / static, 0.67-0.89 on train
    # low-texture rooms 016 / 034, rooms 022 / 040 / 046 never kept a map; with the ratio 0.3
    # these rooms track as at 30 (1.00 / 0.95 / 0.82 / 0.79 / 0.98) and the panel's whole-run
    # geometric-mean ATE is 0.070 m (0.075 at 150 alone, 0.082 at 30;
    # experiments/results/slam_panel_s12.md); test lowtex / static then tracked 1.00 / 0.97
    # (experiments/results/bench_slam_s12.md). Plain matching at 150 tracked 0.48 of
    # val/handheld's frames. lost_min_ratio 0: below lost_min_tracked alone. Keyframes made by
    # a frame then lost (withheld, at 0.3): panel 0.079 (val/fast 0.105, but room_014 0.068 ->
    # 0.460), so a frame that is lost may still have made a keyframe
    lost_min_tracked: int = 150
    lost_min_ratio: float = 0.3
    # weak prior of each frame's camera centre at the constant-velocity prediction, worth this
    # many 1-px observations (scale-free; see Slam._motion_prior); 0: none (ORB-SLAM has none).
    # Used in every pose optimisation of normal tracking (also the local-map step after a
    # reference-keyframe fallback), not in relocalisation.
    # Off: mixed on the 12-sequence panel, val/mav + 11 train rooms (slam_diagnose.py; blurred
    # fast rooms 002/038/044/014 at exposure 0.012 s, furnished). At 20 the panel's geometric-
    # mean ATE fell 0.179 -> 0.130 m, from a blurred pan's scale collapse fixed (room_038
    # 0.862 -> 0.019 m) and room_002 0.356 -> 0.091, but 6 of 12 got worse (room_044 0.201 ->
    # 0.725, room_005 0.070 -> 0.126, val/mav 0.046 -> 0.064); at 5, val 0.043 and room_038
    # collapses again (0.875)
    motion_prior: float = 0.0
    # > 0: the prior acts only along the directions in which the previous frame's points held
    # its centre with less information than this many 1-px observations (rotation
    # marginalised out; unit (fx / d)^2 as motion_prior): where a step looks like a turn.
    # Off: with motion_prior 20, gate 2 on the panel (triangulation_min_depth_ratio 0.3) the
    # geometric-mean ATE moved 0.105 -> 0.113 m (at ratio 0.2: 0.122 -> 0.084, room_044 0.460
    # -> 0.072, but train rotation room_003 split into 4 maps, 0.91 tracked); gate 4 let
    # room_038 collapse (0.882 m). Applied in every frame's prior instead (re-decided inside
    # the pose rounds on the initial N_f ties), gate 2 raised val/mav to 0.365 m
    motion_prior_gate: float = 0.0
    local_keyframes: int = 10  # covisible keyframes whose points form the local map
    # initialisation
    init_min_features: int = 100
    # the initialiser follows a reference feature where no detection is (flow_associate's
    # carried features). Those on train room_008@mav35's bare wall missed the true geometry by
    # 5.5 px (median) after 5 frames and fed a wrong homography; but without them the MAV
    # stand-ins lost their starts (tracked 0.61 / 0.66 / 0.79 on rooms 011 / 000 / 014, from
    # 1.00 / 1.00 / 0.975; panel stopped there: slam_panel_s13/init_carry_false_partial.jsonl)
    init_carry: bool = True
    init_min_matches: int = 100
    # ORB-SLAM's 50. Tried 150 (2026-12-23, experiments/results/slam_panel_s9.md): on the
    # 17-sequence panel val/degenerate_static 0.070 -> 0.019 m (it no longer started at frame
    # 92 from 100 points), 15 of 17 runs unchanged; but in bench_slam plain matching then never
    # initialised on test/degenerate_rotation (0 of 400 frames), and relaxed to 50 with the
    # parallax after init_relax_frames the val gain was gone (0.070: that start comes after
    # the relaxation). Back to 50
    init_min_triangulated: int = 50
    # ORB-SLAM takes 1 deg; at 320x240 a 1-deg pair of frames a few cm apart fixes the
    # translation direction badly and the map inherits it (tuned on train rooms and val).
    # 5, not 3 (2026-12-22, the 17-sequence panel of slam_diagnose.py with all six val
    # sequences): val/handheld initialised at frame 10 at 3 deg with the direction of travel
    # 79 deg off and its map shrank 5x over 60 frames (ATE 0.311 m; 0.062 at 5). Panel
    # geometric-mean ATE 0.0761 -> 0.0648 m, and 0.0813 -> 0.0702 with --dither 1; 4 gave
    # 0.0770. Worse at 5: val/degenerate_static (0.018 -> 0.069, dither 0.022 -> 0.056: it
    # initialises 12 frames later, tracking 100 points there instead of 236) and, in the
    # dithered run only, train room_002 blurred (0.073 -> 0.688);
    # experiments/results/slam_panel_val6.md
    init_min_parallax_deg: float = 5.0
    init_fallback_parallax_deg: float = 1.0  # ORB-SLAM's, taken after init_relax_frames frames
    init_relax_frames: int = 30
    # a moving camera whose reference keeps fewer than this fraction of its features followed
    # takes the current frame as the new reference (0: off; ORB-SLAM resets below 100
    # matches only, init_min_matches here): the view left the reference while it waited for
    # parallax. val/degenerate_static turns 40 deg from its static start: 1000 -> 106
    # followed, and the map started from 100 points at frame 91 (ATE 0.067 m); at 0.15 it
    # starts at frame 100 from frame 87 with 395 (0.016). On the 22-sequence panel
    # (slam_diagnose.py --panel, experiments/results/slam_panel_s25/) the whole-run
    # geometric-mean ATE went 0.0713 -> 0.0648 m, and 0.0688 -> 0.0591 with --dither 1
    # (4 and 6 starts changed, one run worse in each: room_034 0.109 -> 0.124, room_044
    # 0.274 -> 0.295). 0.25 gave 0.0684 / 0.0603, but with 10 starts changed: val/lowtex
    # 0.035 -> 0.401 (not in its two dithered samples) and, dithered, room_017 furnished
    # tracked 0.60 (a reference dropped just before its essential matrix would have passed,
    # and the next ones waited on ambiguous homographies until frame 310); 0.5 started
    # val/handheld at 1 deg of parallax from 2 frames (0.029 -> 0.281: the resets used up
    # init_relax_frames). On the eight held-out --more rooms two starts changed: room_046
    # 0.174 -> 0.282, room_027 tracked 0.767 -> 1.000 in one map (0.024 -> 0.060 m)
    init_reset_followed_ratio: float = 0.15
    init_homography_ratio: float = 0.4  # R_H = S_H / (S_H + S_F) above this picks H
    # With init_e_fallback (below): H picked but its poses ambiguous (a near-planar view): E is
    # tried, and taken once two frames in a row give its direction of travel within this many
    # degrees (0: at once). Off: an E taken at once can be the planar twin (40 frames of
    # val/mav from frame 10, R_H 0.47: direction of travel 111 deg off, 0.55 deg/frame
    # rotation error; at 20 it waits one frame and is 3.5 deg off, 0.13 deg/frame), but on the
    # panel 20 moved the geometric-mean ATE 0.105 -> 0.099 m while train room_010 tracked 0.90
    # and room_014 0.88 (3 maps) of their frames, below the 95 % target
    init_fallback_confirm_deg: float = 0.0
    # > 0: a homography's reconstruction waits for the next frame's to agree (direction of
    # travel within this many degrees, rotation step within init_confirm_rotation_deg of a
    # rotation-only fit between the two frames' matches; Initializer.confirmed). On the panel
    # every homography initialisation traced was wrong (train room_008 flown with MH_04 from
    # 35 s: frames 0 -> 5, 4.5 cm of travel, 8.9 deg of rotation for 1.2, direction 86 deg
    # off, whole-run ATE 0.532 m; rooms 003 / 010 likewise), every essential one right.
    # Off: at 5 room_008@mav35 fell to 0.023 m but tracked 0.735 (every homography for 100
    # frames was wrong: it waits), and the 19-sequence panel moved 0.0765 -> 0.0777 m
    # (val/degenerate_rotation 0.059 -> 0.087, room_010 0.137 -> 0.167, room_016 0.220 ->
    # 0.192; experiments/results/slam_panel_s13.md)
    init_h_confirm_deg: float = 0.0
    init_confirm_rotation_deg: float = 1.0
    # True: an ambiguous homography (a near-planar view) is followed by E, which can return the
    # homography's wrong twin (seen: direction of travel 111 deg off). False (ORB-SLAM's rule):
    # such a frame is passed over for a later one; backfill (below) then poses the frames
    # waited through. Measured in experiments/results/slam_panel_init.md
    init_e_fallback: bool = False
    # unposed frames just before a new map's reference, among the latest this many (0: off),
    # are tracked backwards from the reference once the map exists, making keyframes as they
    # go (the map grows into what the earlier frames saw)
    backfill_frames: int = 150
    # backfill waits until the new map has this many keyframes, or is lost with more than
    # reinit_max_keyframes, or the stream ends (Slam.finish): mapped backwards from a young
    # map the frames took another scale (150 frames of val/mav initialising at frame 45:
    # ATE 0.093 m at once, 0.029 after 10 keyframes; E fallback without backfill 0.021)
    backfill_after_keyframes: int = 10
    init_sigma: float = 1.0  # px, measurement noise of the model scores
    init_max_frames: int = 60  # frames after the reference before a new reference is taken
    # (the frames waited through are posed against the new map once it exists); frames whose
    # reference features moved less than init_static_px (median) do not count: a static
    # camera keeps its reference until it moves
    init_static_px: float = 2.0
    # keyframes and local mapping
    keyframe_min_frames: int = 3
    keyframe_max_frames: int = 10
    keyframe_min_ratio: float = 0.9  # tracked / reference keyframe's tracked below: keyframe
    # a keyframe, once keyframe_min_frames passed, when the camera turned more than this
    # since the last keyframe (degrees; 0: off): a fast pan leaves the last keyframe's view
    # long before the tracked count falls, since flow keeps the points tied. Off: at 10 on
    # the train/val panel (experiments/results/slam_panel_s17.md) val/fast's 300 frames went
    # 0.259 -> 0.119 m and three of four blurred fast-pan train rooms lower, but the geometric
    # mean stayed (0.0667 -> 0.0665), val/degenerate_rotation rose (0.059 -> 0.064) and
    # val/fast's first 150 frames split into two maps
    keyframe_max_rotation_deg: float = 0.0
    triangulation_keyframes: int = 10  # covisible keyframes searched for new points
    # a covisible keyframe is searched for new points only if its baseline to the new one is
    # at least this fraction of its median scene depth (ORB-SLAM: 0.01)
    triangulation_min_baseline_ratio: float = 0.01
    # the order the covisible keyframes are searched in: "covisibility" (most shared points
    # first, ORB-SLAM) or "baseline" (largest baseline over the partner's median scene depth
    # first; a partner without points first of all); a feature matched in several becomes a
    # point with the first
    triangulation_order: str = "covisibility"
    # untied keyframe detections followed by flow (flow prior only) and triangulated at a
    # keyframe tying fewer than track_below_tied points: the map keeps growing where the
    # descriptors of blurred frames fail (gr_jax/slam/tracks.py). Only as a last resort:
    # used at every keyframe they kept blurred fast pans tracked (train rooms) but raised
    # val/mav's ATE from 0.045 to 0.062-0.068 m (loose flow ends, low-parallax points)
    track_triangulation: bool = True
    track_below_tied: int = 300
    min_parallax_deg: float = 1.0
    triangulation_threshold: int = 50  # Hamming distance of a new match (ORB-SLAM's TH_LOW)
    triangulation_ratio: float = 0.6  # best / second best along the epipolar line
    # a new point nearer than this fraction of either keyframe's median scene depth is
    # dropped (0: off; ORB-SLAM has no such test). On repetitive texture a match one period
    # off along the epipolar line triangulates at a few percent of the true depth with small
    # reprojection error, and such near points carry so much translation information (1/z^2)
    # that they pin the following poses: on train room_017 (furnished) 16 of a frame's 645
    # points at 0.03-0.3x their depth held the camera still for 35 frames of a 1.5 cm/frame
    # walk. Of the points 0.3 drops, 96-100 % lie at the scene's depth in truth (ground-truth
    # depth 0.95-1.11x the frame median; val/mav and train rooms 000, 017, 044). Panel
    # (slam_diagnose.py --panel, 12 sequences) geometric-mean ATE 0.196 -> 0.154 / 0.122 /
    # 0.105 m at 0.1 / 0.2 / 0.3: room_017 0.286 -> 0.042, room_038 0.113 -> 0.021, room_005
    # 0.106 -> 0.045, no sequence worse beyond 4 %. A real object nearer than 0.3x the median
    # of a keyframe's points (a close-up in front of a far background) loses its new points.
    triangulation_min_depth_ratio: float = 0.3
    # duplicate points fused across covisible keyframes after triangulation (ORB-SLAM's
    # SearchInNeighbors: first-order neighbours, and each one's best second-order ones); 0: off.
    # Off by default: with 10 (+5 second order) val/mav's ATE rose 0.047 -> 0.072 m
    # (experiments/slam_diagnose.py); static furnished stand-ins gained a little (room_017
    # 0.293 -> 0.233 m), train room_004:400 0.489 -> 0.472 m (re-measured; the 0.059 -> 0.278
    # first reported for it could not be reproduced at any commit since)
    fuse_keyframes: int = 0
    fuse_second_order: int = 5
    cull_min_found_ratio: float = 0.25
    cull_min_keyframes: int = 3  # a point seen by fewer, 2 keyframes after creation, goes
    local_ba_iterations: int = 10
    # local mapping on its own thread (gr_jax/slam/mapping_thread.py). Experimental: results
    # depend on timing, and on val/mav it cost accuracy (ATE 0.06-1.1 m against 0.047 m
    # synchronous; new points reach tracking only through the local-map search). Off, a run is
    # deterministic
    threads: bool = False
    # failure handling
    relocalize_keyframes: int = 10  # recent keyframes searched for relocalisation
    relocalize_min_inliers: int = 50
    # frames lost before a new map is started (0: never). 10, not 30: on the train rotation
    # and blurred rooms a new map sooner tracked 0.775-0.925 -> 0.923-0.975 of the frames, at
    # ATE -4 % to +28 % (more maps, each with its own scale); relocalisation that has not
    # succeeded in 10 frames rarely did later (experiments/slam_diagnose.py)
    reinit_after_lost: int = 10
    reinit_max_keyframes: int = 5  # a map this small is dropped at once on loss (ORB-SLAM)
    # a new map started after a loss is placed in an earlier map's frame and scale once one
    # of its keyframes relocalises there (Slam._try_align; ORB-SLAM3's map merge without
    # fusing the duplicate points): the earlier maps kept (0: off, every map stands alone),
    # the keyframes of one searched per attempt, the features tied in both maps needed and
    # the most median relative deviation of their depth ratios (the scale's consistency)
    align_maps: int = 2
    align_keyframes: int = 3
    align_min_common: int = 20
    align_max_scale_spread: float = 0.15
    # a motion bridge across a loss (gr_jax/slam/bridge.py): the frames lost are dead-reckoned
    # (rotation from the flow, the lost map's last velocity) and a new map started within
    # bridge_max_frames of the last tracked frame is placed at the bridged pose of its first
    # keyframe, scaled by "depth" (the lost map's median scene depth) or "speed" (the distance
    # the bridge travelled between the new map's two keyframes); a relocalisation in the old
    # map later replaces it. 0: off (a new map stands alone until it relocalises). 60, "depth":
    # on the train/val runs that lost a kept map (four low-texture and rotation rooms) the
    # whole run's ATE went 1.31 / 0.66 / 1.01 / 0.50 -> 0.88 / 0.73 / 0.62 / 0.37 m (geometric
    # mean 0.81 -> 0.62); "speed" was worse than "depth" on two of the four
    # (experiments/results/slam_bridge_s18.md)
    bridge_max_frames: int = 60
    bridge_scale: str = "depth"
    # "cnn": the new map's units per metre of the depth network bridge_model (median of map
    # depth / network depth over a frame's tied points) made the lost map's, in the new map's
    # second keyframe and the lost map's last tracked frame. On the train/val runs that lose a
    # map, its scale error (against the same ratio taken with true depth) was about half of
    # "depth"'s (mean |log error| 0.20 against 0.35, worst 1.9x against 4.0x), but the runs'
    # ATE did not follow (geometric mean of four rooms 0.618 -> 0.675 m; val/fast:150 with
    # keyframe_max_rotation_deg 10: 0.147 -> 0.248 m), so "depth" stays the default
    # (experiments/results/slam_bridge_cnn_s19.md)
    bridge_model: str = "gr_jax_base"  # the depth network of bridge_scale "cnn" and scale_prior_*
    # a scale anchor for monocular maps from the depth network bridge_model (images only: the
    # network reads each new keyframe's image: 2.9 s over val/fast's 63 keyframes, the first
    # call's compile included, experiments/slam_profile.py). A map keeps each keyframe's
    # ratio of map depth to network depth over its tied points (map units per network metre,
    # taken as the keyframe arrives); their median over the latest
    # scale_prior_window keyframes (0: all) is the map's prior scale s. No effect with depth
    # input (pRGBD); 0: off (each of the two uses).
    # scale_prior_gate > 1: a new triangulated point more than this factor off s x the
    # network's depth in either keyframe is dropped. Points triangulated across short
    # baselines come out too near (room_016: 0.45-0.6x the map's scale at baselines of
    # 0.01-0.03 of the scene depth, experiments/results/slam_triangulation_s20.md) and, where
    # the map runs thin, step its scale. 1.6 with a window of 10 on the 22-sequence panel
    # (experiments/results/slam_scale_prior_s21.md): whole-run geometric-mean ATE 0.0765 ->
    # 0.0618 m (0.0875 -> 0.0707 with --dither 1), val/fast 0.260 -> 0.072, room_044 0.495 ->
    # 0.387, room_016 0.240 -> 0.169; val/degenerate_static 0.015 -> 0.068 (the map from its
    # static start, which the old default replaced, survives). With all keyframes as the window
    # (0.0691) the network's wander along a run (val/mav: its depth over true 0.60 -> 1.37
    # over 400 frames, the map's 0.56-0.63) made the gate refuse right points; at 1.4 (all
    # keyframes) 0.0752, room_014 tracking 0.923 of its frames.
    scale_prior_gate: float = 1.6
    scale_prior_window: int = 10
    # the gate drops nothing of a keyframe pair where it would drop more than this fraction of
    # the pair's points that pass the parallax test (1: no such stand-down): the map's scale,
    # or the network's, has moved there, and a gate that refuses every new point starves the
    # map (room_016 with a window of all keyframes: 85-100 % refused after its scale stepped,
    # the map lost). With the window of 10, 0.5 did worse on the panel (0.0693 against
    # 0.0618; val/fast 0.290; measured when the share counted the points the parallax test
    # drops too)
    scale_prior_gate_max_drop: float = 1.0
    # the gate judges only keyframe pairs whose baseline is under this fraction of the larger
    # of their median scene depths (0: every pair). 0.08, where the too-near bias ends, gave
    # 0.0773 (all keyframes as the window, stand-down 0.5) against 0.0733 judging every pair
    scale_prior_gate_max_baseline: float = 0.0
    # a flow track whose point the gate refuses is followed on to a later keyframe, as one short
    # of parallax is, and triangulated again across the wider baseline (false: dropped).
    # On the panel: whole-run geometric-mean ATE 0.0618 -> 0.0631 m (room_014@mav28 0.043 ->
    # 0.097, room_016 0.169 -> 0.190; better: room_008@mav35 0.580 -> 0.338, three maps ->
    # one; experiments/results/slam_panel_s22/keep_tracks.jsonl)
    scale_prior_gate_keep_tracks: bool = False
    # scale_prior_baseline > 0: local BA holds each monocular keyframe observation weakly to
    # s x the network's depth at it, through the virtual right point of pRGBD with bf = fx *
    # scale_prior_baseline * s (network metres); its outlier test stays the pixels' 2-dof
    # one. 0.01 alone (no gate) on val/fast: 0.260 -> 0.946 m, the scale still stepping at
    # frame 88 (experiments/results/slam_panel_s21/ba_prior001_gate0_val_fast.jsonl)
    scale_prior_baseline: float = 0.0
    # > 0: a monocular keyframe that still ties fewer of its features than this to map points
    # after local mapping's triangulation makes points of its untied ones at s x the network's
    # depth (as pRGBD does from its depth, but not held to it in BA): a camera that turns onto
    # unmapped ground in a pure rotation, or a bare view triangulation cannot keep up with,
    # keeps points to track (train/room_015: 800 -> 23 tied points over a 20-degree pure
    # rotation, then lost for the last 83 of its 400 frames). 0: off
    seed_prior_below: int = 0
    # map points handed to refinement (paper Sec. 3.2)
    refine_min_keyframes: int = 5
    refine_max_error_px: float = 1.0
    # and no deeper than this multiple of the frame's median point depth: a point of near-zero
    # parallax drifts far in BA (seen at 300x the median in a 40-frame map) and would carry a
    # meaningless depth into refinement's map-point loss and scale alignment; 0: no bound
    refine_max_depth_ratio: float = 10.0
    # and with a predicted relative depth error (final_alignment.point_depth_error: the RMS of
    # its keyframe reprojection errors, at least refine_min_residual_px, over fx times its
    # widest ray angle) within this; 0: no bound (the default). At 0.03 val/handheld's frame
    # points were 1.2 % off at the median and 4.6 % over 10 % (against 2.8 % and 17 %), half as
    # many, and the depth refined from them (with final_align_drop_above 0.5) was not better
    # (experiments/results/noGT_s16.md): past that level, how many points there are counts
    # more for refinement than how exact they are
    refine_max_depth_error: float = 0.0
    refine_min_residual_px: float = 0.25
    # which points `gr-jax slam` writes to observations.txt (and `gr-jax run --slam` refines
    # with): "final", each frame's observations filtered against the map at the end of the run
    # (keyframe counts, positions and poses after the last BA: a point seen in 5 keyframes
    # only later counts in the early frames too), or "tracked", what each frame's TrackResult
    # held when it was tracked (the online system's view; the pRGBD loop always uses it)
    refine_points: str = "final"
    # at the end of the run (Slam.finish), each point's keyframe observations are aligned to
    # its reference observation's patch by Lucas-Kanade (window px, pyramid levels, the most
    # forward-backward error and shift in px), then one BA over all keyframes of the current
    # map (final_ba_iterations; 0: alignment only). Moves its points, its keyframes and the
    # frames posed relative to them (gr_jax/slam/final_alignment.py); keeps the
    # images of its keyframes and of the frames that may become one meanwhile
    final_alignment: bool = True
    final_align_window: int = 11
    final_align_levels: int = 1
    final_align_max_fb_px: float = 0.3
    final_align_max_shift_px: float = 3.0
    # a point's observations that could not be aligned leave the map where at least this
    # fraction of its other observations aligned (> 1: never, the default; 0: always). At 0.5,
    # val/handheld's frame points are 2.2 % off at the median (2.8 % kept); with the depth
    # bound below at 0.03 too, the depth refined from them was no better on val/handheld and
    # val/mav (experiments/results/noGT_s16.md). At 0, val/mav kept 15k of 73k frame points and
    # its ATE went 0.023 -> 0.044 m
    final_align_drop_above: float = 2.0
    final_ba_iterations: int = 10
    final_ba_max_keyframes: int = 400
    # pseudo-RGBD (paper Sec. 3.1): "prgbd" gives track() each frame's depth, predicted by the
    # depth network (`gr-jax slam` and `gr-jax run --slam` run the pretrained model); "mono":
    # images only. With depth, a map starts from one frame (the network's scale, no two-view
    # initialisation), every keyframe's untied features with depth become points, and local BA
    # holds each observation with depth to it through ORB-SLAM's virtual right point
    # u - bf / d, bf = fx * depth_baseline (smaller: the depth is trusted less; 0: points from
    # depth only, BA on reprojection alone). Depth outside [depth_min, depth_max] is none
    mode: str = "mono"
    depth_baseline: float = 0.05
    depth_min: float = 0.1
    depth_max: float = 10.0
    seed: int = 0  # OpenCV's RANSAC generator

    def __post_init__(self) -> None:
        if self.n_features < 50 or self.n_levels < 1 or self.scale_factor <= 1.0:
            raise ValueError("SlamConfig: need n_features >= 50, n_levels >= 1, scale_factor > 1")
        if not 0 < self.flow_pose_fraction <= 1:
            raise ValueError("SlamConfig.flow_pose_fraction: expected in (0, 1]")
        if self.refine_points not in ("final", "tracked"):
            raise ValueError(f"SlamConfig.refine_points: expected 'final' or 'tracked', got "
                             f"{self.refine_points!r}")
        if self.final_align_window < 3 or self.final_align_levels < 0 \
                or not self.final_align_max_fb_px > 0 or not self.final_align_max_shift_px > 0 \
                or self.final_ba_iterations < 0 or self.final_ba_max_keyframes < 2 \
                or not self.refine_max_depth_error >= 0 or not self.refine_min_residual_px > 0:
            raise ValueError("SlamConfig: final_align_window >= 3, final_align_levels >= 0, "
                             "final_align_max_fb_px > 0, final_align_max_shift_px > 0, "
                             "final_ba_iterations >= 0, final_ba_max_keyframes >= 2, "
                             "refine_max_depth_error >= 0 (0: off) and refine_min_residual_px > 0 "
                             "expected")
        if self.mode not in ("mono", "prgbd"):
            raise ValueError(f"SlamConfig.mode: expected 'mono' or 'prgbd', got {self.mode!r}")
        if not (self.depth_baseline >= 0 and 0 < self.depth_min < self.depth_max):
            raise ValueError(f"SlamConfig: depth_baseline >= 0 and 0 < depth_min < depth_max "
                             f"expected, got {self.depth_baseline}, {self.depth_min}, "
                             f"{self.depth_max}")
        if self.seed_prior_below < 0:
            raise ValueError(f"SlamConfig: seed_prior_below >= 0 (0: off) expected, got "
                             f"{self.seed_prior_below}")
        if not (self.scale_prior_baseline >= 0 and
                (self.scale_prior_gate == 0 or self.scale_prior_gate > 1) and
                0 < self.scale_prior_gate_max_drop <= 1 and
                self.scale_prior_gate_max_baseline >= 0 and self.scale_prior_window >= 0):
            raise ValueError(f"SlamConfig: scale_prior_baseline >= 0, scale_prior_gate 0 (off) "
                             f"or > 1, scale_prior_gate_max_drop in (0, 1], "
                             f"scale_prior_gate_max_baseline >= 0 and scale_prior_window >= 0 "
                             f"expected, got "
                             f"{self.scale_prior_baseline}, {self.scale_prior_gate}, "
                             f"{self.scale_prior_gate_max_drop}, "
                             f"{self.scale_prior_gate_max_baseline}, "
                             f"{self.scale_prior_window}")
        if self.min_tracked < 6:
            raise ValueError("SlamConfig.min_tracked: a pose needs >= 6 points")
        if not self.lost_min_ratio >= 0:
            raise ValueError(f"SlamConfig.lost_min_ratio: expected >= 0 (0: off), got "
                             f"{self.lost_min_ratio}")
        if not 0 <= self.triangulation_min_depth_ratio < 1:
            raise ValueError(f"SlamConfig.triangulation_min_depth_ratio: expected in [0, 1) "
                             f"(0: off), got {self.triangulation_min_depth_ratio}")
        if not self.triangulation_min_baseline_ratio >= 0:
            raise ValueError(f"SlamConfig.triangulation_min_baseline_ratio: expected >= 0, got "
                             f"{self.triangulation_min_baseline_ratio}")
        if self.triangulation_order not in ("covisibility", "baseline"):
            raise ValueError(f"SlamConfig.triangulation_order: expected 'covisibility' or "
                             f"'baseline', got {self.triangulation_order!r}")
        if not self.motion_prior_gate >= 0:
            raise ValueError(f"SlamConfig.motion_prior_gate: expected >= 0 (0: no gate), got "
                             f"{self.motion_prior_gate}")
        if not (self.init_h_confirm_deg >= 0 and self.init_fallback_confirm_deg >= 0
                and self.init_confirm_rotation_deg > 0):
            raise ValueError(f"SlamConfig: init_h_confirm_deg and init_fallback_confirm_deg "
                             f">= 0 (0: off) and init_confirm_rotation_deg > 0 expected, got "
                             f"{self.init_h_confirm_deg}, {self.init_fallback_confirm_deg}, "
                             f"{self.init_confirm_rotation_deg}")
        if not 0 <= self.init_reset_followed_ratio < 1:
            raise ValueError(f"SlamConfig.init_reset_followed_ratio: expected in [0, 1) (0: off), "
                             f"got {self.init_reset_followed_ratio}")
        if self.backfill_frames < 0:
            raise ValueError(f"SlamConfig.backfill_frames: expected >= 0 (0: off), got "
                             f"{self.backfill_frames}")
        if self.backfill_after_keyframes < 0:
            raise ValueError(f"SlamConfig.backfill_after_keyframes: expected >= 0, got "
                             f"{self.backfill_after_keyframes}")
        if not self.motion_prior >= 0:
            raise ValueError(f"SlamConfig.motion_prior: expected >= 0 (0: off), got "
                             f"{self.motion_prior}")
        if not self.keyframe_max_rotation_deg >= 0:
            raise ValueError(f"SlamConfig.keyframe_max_rotation_deg: expected >= 0 (0: off), "
                             f"got {self.keyframe_max_rotation_deg}")
        if self.align_maps < 0 or self.align_keyframes < 1 or self.align_min_common < 3:
            raise ValueError(f"SlamConfig: align_maps >= 0 (0: off), align_keyframes >= 1 and "
                             f"align_min_common >= 3 expected, got {self.align_maps}, "
                             f"{self.align_keyframes}, {self.align_min_common}")
        if self.bridge_max_frames < 0 or self.bridge_scale not in ("depth", "speed", "cnn"):
            raise ValueError(f"SlamConfig: bridge_max_frames >= 0 (0: off) and bridge_scale "
                             f"'depth', 'speed' or 'cnn' expected, got {self.bridge_max_frames}, "
                             f"{self.bridge_scale!r}")
        if not self.align_max_scale_spread > 0:
            raise ValueError(f"SlamConfig.align_max_scale_spread: expected > 0, got "
                             f"{self.align_max_scale_spread}")

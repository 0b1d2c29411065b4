"""Parameters of NLOS detection and correction (Table 1 of Wen et al. 2019).

Table 1's ``ele_thres`` (20 deg) is the elevation mask of positioning
(sec. 4.2), not a detection rule: fgnlos applies it once, where the
RangeTable's ``usable`` flag is built, so that every method (``wls`` included)
sees the same satellites. Table 1's ``a, A, F`` belong to the weighting model
(eq. 12). Neither is repeated here.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from fgnlos.errors import ConfigError

NO_REFLECTOR_POLICIES = ("perceived", "downweight", "exclude", "paper")


@dataclass(frozen=True)
class NlosParams:
    """Thresholds of Algorithm 3 and the correction's noise model.

    s_threshold_deg2 : S_threshold [deg^2]. Skyplot coordinates are degrees of
        zenith angle (radius 90 deg - elevation, centre O = zenith), so S is an
        area in deg^2. For a satellite inside the edge's azimuth sector and
        beyond the edge, S = 2 S_SEF = |EF| * h (chord length times the
        satellite's distance from the chord, both in deg): the satellite must be
        at least S_threshold / |EF| degrees beyond the chord to be NLOS.
    snr_threshold_dbhz : C/N0 above which a satellite is LOS whatever the
        geometry (Algorithm 3 line 13: strictly greater is LOS).
    theta_thres_deg : theta_thres: a satellite whose azimuth (angle at O) is
        within this of either end of an edge is LOS for that edge (the
        extended edge's ends are uncertain). Strictly smaller is LOS.
    joint_gap_m : an edge end within this horizontal distance of another
        facade's end is a joint, not an end: theta_thres is not applied there
        to satellites below both tops (see ``detection.joint_elevation_rad``).
        Algorithm 1 clusters a continuous wall into ONE bounding box, so the
        paper's edges had no internal ends; a city model or the plane
        segmentation cut walls into per-building facades, whose joints must
        not open 2 x 5 deg gaps of false LOS. 0 restores the literal
        per-facade margin.
    no_reflector : what ``wls_nc_reflector`` does with an NLOS satellite for
        which neither a single nor a double reflection is found: 'downweight'
        (keep the uncorrected measurement with sigma * no_reflector_sigma_scale,
        which keeps availability -- the paper's argument against exclusion,
        Tables 2-3 -- while its unknown positive bias counts little), 'exclude',
        'paper' (fall back to eq. 7-9 with alpha the perpendicular distance to the
        wall across the street from the blocking one, ``correction.fallback_alpha_m``;
        see fallback_sigma_frac), or 'perceived' (default): 'paper'
        where the facades are perceived (``Facades.has_sigma``: LiDAR perception,
        the facade map), 'downweight' where they are not (the city's true
        facades, a building map). Reason: a perceived set misses most walls (the
        scan sees ~7 of the ~24 facades within 100 m), so a blocked row that no
        perceived facade reflects is most likely reflected by a wall the scan
        did not see, across a street whose scale the blocking wall's distance
        gives; a complete city model leaves no wall unseen, so there a row
        without a reflection path is diffracted or reflected far away, and a
        street-scale delay would be a bias of its own. Measured on tuning seeds
        11-15, LiDAR only (``python -m fgnlos.map_study --lidar --sources lidar
        --seeds 11,12,13,14,15``), wls_nc_reflector/wls 'downweight' -> 'perceived' (alpha d_B):
        canyon2 0.95 -> 0.85, canyon1 0.60 -> 0.59 (fgo_window_nc_reflector_huber /
        fgo_window_huber 0.52 -> 0.50, 0.44 -> 0.41); with true facades (seeds
        11-13) 'paper' was worse than 'downweight' (canyon2 0.539 -> 0.545, canyon1
        0.432 -> 0.442), which 'perceived' keeps.
    no_reflector_sigma_scale : sigma multiplier of 'downweight' (3; was 10, which
        acts almost like exclusion and loses the geometry the paper keeps).
    delay_sigma_frac : k of the corrected-measurement noise
        sigma' = sqrt(sigma^2 + (k * delay)^2): the correction's own uncertainty
        (wrong reflector, facade distance error) grows with the delay. 0.1 (was
        0.25): single-bounce corrections from LiDAR facades were measured at MAE
        1.9 m on a mean delay of 12 m; inflating more hands the fix to the
        undetected NLOS rows (20 simulated drives, fgnlos.nlos.diagnosis). Measured
        again with weak_sigma_scale 3 (tuning seeds 11-20, presets and 16 m streets),
        0.1/0.2/0.3: wls_nc_reflector / wls canyon2 0.734/0.760/0.786 (16 m
        0.764/0.775/0.789), canyon1 0.553/0.558/0.577.
    fallback_sigma_frac : k of sigma' = sqrt(sigma^2 + (k * delay)^2) for a row that
        ``no_reflector: paper`` corrects (no single or double reflection found).
        That fallback is eq. 7-9 with alpha read as Fig. 6 draws it, a
        perpendicular distance (``correction.fallback_alpha_m``: to the wall across
        the street from the blocking one, bounded by the street's width), not eq. 2's
        distance to the facade's centre, which grows with the length a
        facade map gives a wall (a merged 80 m wall 8 m away has its centre 40 m
        off): on tuning seeds 11-13 the centre distance overstated single-bounce
        delays by 11-18 m on average, the perpendicular one by -1 to +4 m. It stays
        a street-scale guess (MAE 15-20 m on reflected rows, 0.66-0.72 of the true
        delay), yet weighting it that honestly was worse: the fix then leans on
        the rows whose correction falls short (towers set back behind a
        list-extended podium) and on undetected NLOS rows, all biased the same
        way. 0.2 was the best of 0.1/0.2/0.3/0.5 on tuning seeds 11-15 (alpha
        then the blocking wall's distance)
        (wls_nc_reflector/wls, canyon2 0.857/0.853/0.862/0.891, canyon1
        0.607/0.591/0.586/0.586), against 0.952/0.599 with 'downweight'. In
        narrower streets the balance tips the other way only on canyon1: tuning
        seeds 11-13 with 16 m streets, 0.2/0.5/1.0 gave canyon1 0.878/0.785/0.741
        but canyon2 0.841/0.875/0.936, and at the presets' widths canyon2
        0.855/0.904/0.978 (canyon1 0.547/0.554/0.568): kept at 0.2. With
        weak_sigma_scale 3 (tuning seeds 11-20) 0.5 helps canyon1 at every width
        (14 m 0.771 -> 0.739, 16 m seeds 11-13 0.958 -> 0.876) and costs canyon2 at
        28 m (0.620 -> 0.646), level elsewhere (presets 0.734 -> 0.729 on seeds 14-20,
        0.702 -> 0.715 on 11-13): still 0.2, canyon2 being the tighter target.
    diffraction_excess_m : an NLOS satellite whose knife-edge path over its
        blocking top edge is longer than the direct one by less than this [m]
        is left uncorrected (flagged, pseudorange and sigma untouched): just
        behind an edge the diffracted signal (delay = that excess path,
        centimetres) is stronger than any reflection. 0 (default) corrects every
        flagged row: with 0.3 m on the tuning drives (seed 11, both presets) the
        wls_nc_reflector error rose (10.6 -> 13.2 m, 26.5 -> 27.4 m), since the
        reflected rows just behind an edge lose their correction too. Nor does it
        pay on the fallback rows alone (no perceived reflector, where a diffracted
        row's perceived excess is 0.3-1.7 m in the median against 5-15 m for the
        reflected ones): 0.5/1/2 m raised canyon1's ratio on tuning seeds 11-13
        from 0.547 to 0.571/0.585/0.599 and left canyon2 and 16 m streets as they
        were, since the fallback's over-correction of diffracted rows offsets its
        under-correction of double bounces. With weak_sigma_scale 3 (tuning seeds
        11-20) 0.5/1 m are worse still: presets canyon1 0.553 -> 0.618/0.638, canyon2
        0.734 -> 0.747/0.754, 16 m canyon2 0.764 -> 0.791/0.794.
    facade_margins : facades that carry their uncertainty (``Facades.end_sigma_m``,
        ``top_sigma_m``: perception and the facade map) get per-end theta and a
        per-facade S_threshold from it (``detection.facade_margins``); facades
        without (truth, building maps) keep theta_thres and s_threshold_deg2.
        False: the fixed Table 1 margins everywhere. Measured (seeds 1-5, both
        presets): recall over rows delayed > 2 m, worst seed, 0.848/0.828 ->
        0.860/0.857, at a worst precision of 0.9805/0.9786; the height-noise sweep
        (Table 6) keeps fewer of its noise-free detections at 8 m (98.1 -> 93.9 %).
    margin_z : a satellite within margin_z standard deviations of an edge's top
        is not judged by that edge. 2 (95 % of a normal error): set by
        reasoning; on tuning seeds 11-13 it was checked, not fitted. A top's
        error is one-sided where the height list raised it (a tower's roof over a
        podium: the false positives of ``fgnlos.false_positive_study`` are almost
        all such tops), so the top keeps the wide margin; 1 lowered Table 6's P_s
        at 2 m on tuning seeds 11-16 from 99.89 to 98.84 %.
    end_margin_z : the same for an edge's ends (theta_end). 1: an end's error is
        two-sided (voxel centroids, occluders, the heading), and a false positive
        costs the fix about what a miss does (a LOS row given a 10-20 m correction,
        an NLOS row left with its 10-30 m delay), so the margin is kept only as
        wide as the precision the labels promise needs. Measured on tuning seeds
        11-20, LiDAR only (``python -m fgnlos.map_study --lidar --sources lidar
        --seeds 11,...,20 --set nlos.end_margin_z=...``), 2 -> 1: precision
        canyon2 0.994 -> 0.993, canyon1 0.986 -> 0.986; recall_over_2m 0.854 ->
        0.881, 0.883 -> 0.903; wls_nc_reflector / wls 0.82 -> 0.81, 0.66 -> 0.64;
        fgo_window_nc_reflector_huber / fgo_window_huber 0.52 -> 0.47, 0.51 ->
        0.50. The sweeps on tuning seeds 11-16 lose a little (Table 7 at 1 deg
        99.79 -> 99.67 %, Table 6 at 8 m 97.77 -> 97.27 %, at 2 m 99.89 both):
        rows nearer an end are labelled NLOS, and a few of those flip under noise.
    min_reflection_loss_db : C/N0 rule relative to the drive's own LOS level
        (``fgnlos.nlos.cn0_template``), besides Table 1's fixed snr_threshold_dbhz: a
        satellite whose C/N0 is within this many dB of the LOS level at its elevation
        (the 90th percentile of the rows no facade blocks) is too strong to be reflected
        and is LOS. Why: Table 1's 45 dB-Hz is one receiver's number. A direct signal's
        C/N0 rises with elevation, so 45 dB-Hz calls a 40 deg LOS signal of the simulator
        (mean 44.6 dB-Hz) weak 60 % of the time, and all the false positives of tuning seed
        canyon1/15 are one such satellite behind a list-raised top; the TST u-blox
        reaches 45 dB-Hz on 0.9 % of its LOS rows below 50 deg, so there the fixed rule
        never speaks. 5 dB (inf: Table 1's rule alone) was chosen on tuning seeds 11-20,
        LiDAR only (``python -m fgnlos.map_study --lidar --sources lidar --seeds
        11,...,20 --set nlos.min_reflection_loss_db=...``), inf -> 4 -> 5: precision
        canyon1 0.986 -> 0.999 -> 1.000 (worst seed 0.966 -> 0.996 -> 0.998), canyon2
        0.993 -> 0.998 -> 0.999 (0.986 -> 0.990 -> 0.994); recall_over_2m 0.903 ->
        0.903 -> 0.903, 0.881 -> 0.880 -> 0.878; wls_nc_reflector / wls 0.64 -> 0.64
        -> 0.64, 0.81 -> 0.81 -> 0.81; window ratio 0.50 -> 0.49 -> 0.49, 0.47 -> 0.47
        -> 0.47. A level at the median of those rows instead (3 dB) lost recall
        (0.874, 0.839): deep in a canyon the unperceived walls' NLOS rows are most of a
        low band's clear rows. On the real TST drive (LOS / NLOS by the building model at
        the true position) 5 dB calls 38 % of the LOS rows and 4.4 % of the NLOS rows
        strong.
    weak_sigma_scale : sigma multiplier, in ``wls_nc`` / ``wls_nc_reflector`` (and the graphs
        that take their rows), of a usable row that Algorithm 3 calls LOS although its C/N0
        lies more than min_reflection_loss_db under the drive's LOS level (the same level
        and margin as the rule above, read the other way: as weak as a reflection;
        ``correction.weak_rows``); only on perceived facades (``Facades.has_sigma``), as
        ``no_reflector: perceived`` reasons: the scan misses most walls, so such a row is
        NLOS off a wall it did not see (or diffracted over an edge), and nothing can
        correct it. 1 turns it off. Measured on the simulator's truth (tuning seeds 11-13,
        both presets, LiDAR only): those rows are LOS in 0-2 % of cases, and the NLOS rows
        among them carry a mean bias of 5-19 m (rms 17-43 m) while their eq. 12 sigma is
        2.3-2.5 m: with their true C/N0 loss (10-13 dB median under the LOS level) eq. 12
        inflates sigma by under 2x. The missed NLOS rows cost the corrected fix about as much
        as its correction errors did (``fgnlos.budget_study``'s ``missed_corrected``). 3, the 'downweight'
        scale (no_reflector_sigma_scale: a row known to be off the direct path whose delay
        is unknown), chosen from {1, 2, 3} on tuning seeds 14-20 at street widths 14, 16,
        28 m and the presets' (harness replaying ``apply_nlos`` on the same perception),
        wls_nc_reflector / wls 1 -> 2 -> 3: canyon1 0.746/0.731/0.751 (14 m),
        0.726/0.659/0.642 (16 m), 0.673/0.607/0.583 (22 m), 0.512/0.468/0.461 (28 m);
        canyon2 0.855/0.829/0.829 (14 m), 0.803/0.752/0.747 (16 m), 0.790/0.749/0.749
        (18 m), 0.782/0.634/0.607 (28 m); fgo_window_nc_reflector_huber /
        fgo_window_huber canyon1 0.540 -> 0.463, canyon2 0.476 -> 0.423 at the presets.
        Where it loses: canyon1 at 16 m, seeds 11-13, 0.878 -> 0.958 (seed 13 11.5 ->
        14.6 m): in a narrow street the weak rows are mostly diffracted (delay ~0.2 m),
        and with them down-weighted a wrong 70 m-short correction of the few remaining
        rows takes the fix. On the presets' tuning seeds 11-20 (``python -m
        fgnlos.map_study --lidar --sources lidar --seeds 11,...,20``) the ratios went
        0.64 -> 0.55 (canyon1) and 0.81 -> 0.73 (canyon2), the window's 0.49 -> 0.44 and
        0.47 -> 0.43; labels, recall and precision do not change. The building map's
        facades (``lidar+map``) have no sigma and do not take the rule (a map supplies
        the walls the scan misses; forced on, seeds 11-13: wls_nc_reflector / wls 0.52 ->
        0.49, 0.86 -> 0.79, the window unchanged). On the real TST u-blox, whose LOS C/N0
        spreads far wider than the simulator's, the same rule on every row (no LiDAR there)
        down-weights 59 % of the building model's LOS rows and 95 % of its NLOS rows, and
        WLS improves a little (17.22 -> 16.73 m mean, ``tests/nlos/test_map_tst.py -k weak``).
        Past the grid's edge it loses (tuning seeds 14-20, same harness, 3 -> 5 -> 10):
        canyon2 0.749 -> 0.771 -> 0.815 (presets), 0.829 -> 0.837 -> 0.851 (14 m); canyon1
        0.583 -> 0.572 -> 0.585 (presets), 0.751 -> 0.793 -> 0.865 (14 m).
    list_column_radius_m : ``wls_nc_reflector`` refuses a single reflection whose ray toward
        the satellite passes under the roof of a building of the height list
        (``Facades.list_columns_enu_m``, ``correction._column_blocked``): the list knows the
        buildings the scan does not see (a tower behind the front row, the far side of a
        junction). A list gives a building as one point and a height, so it is taken as a
        column of this radius about its point [m]; 10 m is half the narrowest street front
        a building has (20-60 m, ``fgnlos.lidar.heights``), so the column stays inside the
        footprint. 0 turns it off. Why: on the simulator's truth (canyon2 preset, tuning seeds
        11-13, LiDAR only) 183 of 1132 single-reflector corrections had that ray blocked by
        a building the scan had not seen (mean error -26.5 m), and 244 more reflected off a
        podium above its real top (-20.7 m; a list gives a podium its tower's height); at the
        true position, columns of 10 m refuse 56 % and 20 % of them, and 1 % of the 703 right
        reflections. As run (columns at the prior position that Algorithm 2 uses,
        ``python -m fgnlos.map_study --lidar --sources lidar --seeds 14,...,20`` with
        ``--set nlos.list_column_radius_m=0`` for off), wls_nc_reflector / wls off -> on:
        canyon2 0.749 -> 0.734 (presets), 0.830 -> 0.816 (14 m); canyon1 0.583 -> 0.580,
        0.751 -> 0.751; fgo_window_nc_reflector_huber 3.70 -> 3.60 m (canyon2 presets).
        On the check seeds 1-5, measured once: wls_nc_reflector canyon2 13.82 -> 13.81 m
        (presets; seed 4 13.27 -> 13.15), 15.92 -> 15.75 m (16 m); canyon1 7.64 -> 7.62,
        12.37 -> 12.31 m; but the window a little worse, canyon2 4.10 -> 4.25 m (16 m: 4.46
        -> 4.55), canyon1 3.02 -> 3.02 (3.83 -> 3.88).
        Only the single reflector's far leg is tested: the same test on the double bounce's
        leg toward the satellite (tuning seeds 14-20, presets) made canyon2 worse
        (wls_nc_reflector 15.78 -> 15.87 m, the window 3.60 -> 3.78 m) and canyon1 mixed
        (8.52 -> 8.59 m, window 3.38 -> 3.31 m); not adopted.
    shortfall_weight, shortfall_mean_m, shortfall_sigma_m : the error model of the rows
        ``wls_nc_reflector`` corrects on perceived facades (:class:`fgnlos.error_models.NlosShortfall`,
        taken by alternation in every estimator of the correction, :mod:`fgnlos.nlos.shortfall`):
        a corrected row's residual is its own Gaussian, or with prior weight 0.3 a shortfall of
        the predicted delay behind the real one, N(20 m, sigma_row^2 + (6 m)^2) and positive only.
        Why one-sided: a predicted path that is not the real one is shorter than it. On the
        simulator's truth (canyon2 preset, tuning seeds 11-13) 427 of 1130 single-reflector
        corrections were 20.7-26.5 m short on average (a ray blocked by an unseen building, a
        podium given its tower's height; ``list_column_radius_m``) and the 'paper' fallback's
        rows 10-16 m short, while the right ones were -0.4 m off: hence weight 0.3 (about the
        short fraction) and mean 20 m. A grid (weight 0.2 / 0.3 / 0.5, mean 15-30 m, sigma 4 /
        6 / 10 m; tuning seeds 11-20 on cached perception, street widths 14 / 16 / preset /
        28 m, both presets, wls_nc_reflector) is a plateau: every point beat no mixture at every
        width, sigma 6 m was best throughout, and (0.3, 20, 6) sits in its middle (canyon2 at
        14 m 0.817 -> 0.734). Exact geometry (``lidar.source: truth``, a building map: facades
        without perception's sigmas) keeps plain weights: there the corrections are right and
        the WLS's residuals are not, so the mixture shifted right rows (tuning seeds 11-12,
        true facades: canyon2 0.616 -> 0.828). The paper's eq. 7-9 correction (``wls_nc``) keeps
        plain eq. 12 weights. 0 weight turns it off. As run (``python -m fgnlos.map_study
        --lidar --sources lidar``, off -> on; off is the figure of ``list_column_radius_m``),
        wls_nc_reflector / wls, tuning seeds 14-20: canyon2 0.734 -> 0.626 (presets), 0.816 ->
        0.702 (14 m); canyon1 0.580 -> 0.545, 0.751 -> 0.677; fgo_window_nc_reflector_huber /
        fgo_window_huber canyon2 0.411 -> 0.363, 0.564 -> 0.471 (14 m); canyon1 0.463 -> 0.456, 0.541 -> 0.506.
        On the check seeds 1-5, measured once: wls_nc_reflector / wls canyon2 0.727 -> 0.647
        (presets; worst seed 0.70), 0.793 -> 0.651 (16 m); canyon1 0.559 -> 0.507, 0.741 ->
        0.681; the window canyon2 0.575 -> 0.480, 0.603 -> 0.527; canyon1 0.448 -> 0.460 (a
        little worse), 0.540 -> 0.499. A 60 s drive can lose (canyon1 seed 1: the window 6.73
        -> 8.68 m, rows 8-9 m short shifted by the 20 m mean; ``tests/nlos/test_lidar_map_sim.py``).
        Cost: 2-4 solves instead of one (``benchmarks/bench_shortfall.py``, canyon2 seed 1, 60 s:
        wls_nc_reflector 2.0x, the window 4.0x its plain solve, medians of 5).
    theta_min_deg : floor of the per-end theta [deg]: the angular error of the
        wall's azimuth that no distance shrinks (plane fit ~0.3 deg on a 10 m
        wall, the heading's error, the facade map's dead reckoning).
    double_bounce : ``wls_nc_reflector`` corrects an NLOS satellite that no single
        facade reflects with the shortest unobstructed double reflection between
        two facades (``correction.double_bounce``), before ``no_reflector``
        applies. In a street canyon a low satellite behind one wall reaches the
        antenna off both walls; the single model finds no reflector for it and
        down-weighting leaves its 20-30 m bias in the fix (simulated tuning seeds
        11-13, both presets: most double-bounce rows fell to 'downweight').
    street_bound : on perceived facades (``Facades.has_sigma``) whose street the scan
        shows (both walls abreast of the antenna, ``correction.street_width_m`` W), a
        single or double reflection whose extra path exceeds 2 W cos(el) -- more than
        any path bouncing inside that street -- is refused: its reflector stands
        beyond the street, where the plane fit's angular error moves the mirror by
        metres and the walls between are unseen. The row is kept uncorrected and
        down-weighted (no_reflector_sigma_scale). True facades and building maps are
        exact geometry and keep such reflections. A bound by reasoning; measured on
        tuning seeds 11-20 (LiDAR only, wls_nc_reflector/wls): canyon2 0.826 -> 0.816,
        canyon1 0.662 -> 0.661; inflating those rows' sigma to the delay instead
        (k = 1) was worse (0.836), and so was refusing them only in epochs with at most
        1 degree of freedom (0.817).
    """

    s_threshold_deg2: float = 10.0
    snr_threshold_dbhz: float = 45.0
    theta_thres_deg: float = 5.0
    joint_gap_m: float = 1.0
    no_reflector: str = "perceived"
    no_reflector_sigma_scale: float = 3.0
    delay_sigma_frac: float = 0.1
    # the 'paper' fallback of rows no facade reflects (fgnlos.nlos.correction.apply_nlos)
    fallback_sigma_frac: float = 0.2
    diffraction_excess_m: float = 0.0
    double_bounce: bool = True
    # the street-width bound of perceived reflections (fgnlos.nlos.correction.apply_nlos)
    street_bound: bool = True
    facade_margins: bool = True
    margin_z: float = 2.0
    end_margin_z: float = 1.0
    theta_min_deg: float = 1.0
    min_reflection_loss_db: float = 5.0
    weak_sigma_scale: float = 3.0
    list_column_radius_m: float = 10.0
    # the delay-shortfall mixture of the reflector's corrected rows (fgnlos.error_models.NlosShortfall)
    shortfall_weight: float = 0.3
    shortfall_mean_m: float = 20.0
    shortfall_sigma_m: float = 6.0

    @property
    def shortfall(self):
        """The :class:`fgnlos.error_models.NlosShortfall` of the corrected rows, None when ``shortfall_weight`` is 0."""
        from fgnlos.error_models import NlosShortfall

        if self.shortfall_weight == 0:
            return None
        return NlosShortfall(float(self.shortfall_weight), float(self.shortfall_mean_m), float(self.shortfall_sigma_m))

    def __post_init__(self):
        for name in ("s_threshold_deg2", "theta_thres_deg", "joint_gap_m", "no_reflector_sigma_scale", "delay_sigma_frac",
                     "diffraction_excess_m", "margin_z", "end_margin_z", "theta_min_deg", "fallback_sigma_frac",
                     "list_column_radius_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float, np.floating)) and np.isfinite(v) and v >= 0):
                raise ConfigError(f"nlos.{name}", f"must be a finite number >= 0, got {v!r}")
        v = self.snr_threshold_dbhz
        if not isinstance(v, (int, float, np.floating)) or np.isnan(v):
            raise ConfigError("nlos.snr_threshold_dbhz", f"must be a number (inf disables the C/N0 rule), got {v!r}")
        v = self.min_reflection_loss_db
        if not isinstance(v, (int, float, np.floating)) or np.isnan(v) or v < 0:
            raise ConfigError("nlos.min_reflection_loss_db",
                              f"must be a number >= 0 (inf: Table 1's fixed threshold alone), got {v!r}")
        v = self.shortfall_weight
        if not (isinstance(v, (int, float, np.floating)) and 0 <= v < 1):
            raise ConfigError("nlos.shortfall_weight", f"must be a number in [0, 1) (0 turns the shortfall mixture off), got {v!r}")
        for name in ("shortfall_mean_m", "shortfall_sigma_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float, np.floating)) and np.isfinite(v) and v > 0):
                raise ConfigError(f"nlos.{name}", f"must be a finite number > 0, got {v!r}")
        if self.no_reflector not in NO_REFLECTOR_POLICIES:
            raise ConfigError("nlos.no_reflector", f"must be one of {', '.join(NO_REFLECTOR_POLICIES)}, got {self.no_reflector!r}")
        for name in ("no_reflector_sigma_scale", "weak_sigma_scale"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float, np.floating)) and np.isfinite(v) and v >= 1):
                raise ConfigError(f"nlos.{name}", f"must be a finite number >= 1, got {v!r}")

    @classmethod
    def from_dict(cls, d: dict | None, prefix: str = "nlos") -> "NlosParams":
        """Build from a config mapping; unknown keys raise ConfigError naming the key."""
        d = dict(d or {})
        known = {f.name for f in fields(cls)}
        for key in d:
            if key not in known:
                raise ConfigError(f"{prefix}.{key}", f"unknown key (known: {', '.join(sorted(known))})")
        out = {}
        for key, v in d.items():
            if key in ("double_bounce", "facade_margins", "street_bound"):
                b = {"true": True, "1": True, "yes": True, "on": True, "false": False, "0": False, "no": False, "off": False}
                if not isinstance(v, bool) and str(v).strip().lower() not in b:
                    raise ConfigError(f"{prefix}.{key}", f"must be true or false, got {v!r}")
                v = v if isinstance(v, bool) else b[str(v).strip().lower()]
            elif key != "no_reflector":
                try:
                    v = float(v)
                except (TypeError, ValueError):
                    raise ConfigError(f"{prefix}.{key}", f"must be a number, got {v!r}") from None
            out[key] = v
        return cls(**out)

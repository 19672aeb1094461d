"""Counting around the impact: the crushed zone, radials leaving it, n(r), and the rings.

The crack skeleton is resampled on circles around the centre (polar space, rows angle,
columns radius) and opened with a short segment along the radius, which keeps what runs
outwards (radial and branch cracks) and drops rings, scene edges across the rays and specks
without relying on crack directions (unreliable where wide cracks crowd near the impact).
Inside the crushed zone the radials cannot be told apart, so its edge is where the long
radial tracks begin together. The radial count is the number of tracks through an annulus a
little outside it, 2.5 times as far out as a low percentile of where the tracks begin
(nearer, where that would take it out of the photo).
There the continuous ridge strength at the fine
scales (not the skeleton) is read along each circle with bilinear samples, after a grey
opening by short segments along the radius or slanted from it (a thin crack at an angle to the
radius survives), and each circle's crests mark where a crack crosses it (peaks of that
angular profile above a noise-set floor, apart by a few px of arc, not much weaker than the
circle's strong crests, and not a side lobe beside a much stronger crest): two crowded
cracks whose masks and skeletons merge keep two crests, and a thin crack that rounded
skeleton samples step over still raises the profile. Then gaps along a crack are closed
(real cracks are broken lines; pieces that line up across a longer gap, where a ring crossing
hides the radial's crest, are joined), a track must cross half the annulus (specks and flakes
do not), and each track's crests are counted on every circle. The count is the total on the
longest stretch of circles where it does not change, and it is reported with that circle's
radius: forks and cracks that touch change it from circle to circle, and where it holds it
is least in doubt. The interval comes from stricter and looser track lengths, from the
other counts that hold for a while in the middle of the annulus, from the counts at a lower
and a higher crest floor and from the count without the bar relative to the strong crests.
A second count sums the ridge along the best path of each crack through the annulus (a
dynamic programme over the polar ridge) against what the clutter around gives when each
circle is turned at random: where the crests multiply (a busy scene) or break up (faint
cracks) and the two counts differ much, that path count is the one reported.
The crossing profile n(r)
counts crossings on circles further out (scaled up from the part of each circle inside the
photo); rings are radii where ring-direction pixels cover a
good part of a turn, read with a tolerance that grows with the radius (oblique views), and
standing apart from the crushed zone (whose own fine cracks fade outwards past its edge).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["Counts", "count_cracks"]

RADIAL_COS = 0.57  # |cos| between crack and radius above which a pixel is "radial" (~55 deg)
RING_COS = 0.5  # below which it is "ring-like" (within 30 deg of the tangent)
# The counting annulus starts this many crushed-zone radii out (plus 1 % of the short side):
# radials crowd at the edge of the crushed zone, where wide cracks touch and the crushed zone's
# own fine cracks reach out; they fork further out. On the dev photos, 2.5 gave 0.83 exact on
# easy photos against 0.62 at 1.1 (and 0.62 against 0.46 on medium ones), with no clear change
# on hard and extreme ones.
COUNT_GAP = 2.5
# The percentile of the radial tracks' inner ends that COUNT_GAP multiplies (and inside 1.3
# times which rings are not looked for). As the crushed zone's radius it came out too wide
# where faint cracks show only further out; the reported radius is their first cluster (see
# _first_cluster). Dev photos, true centre, share within 30 % of the renderer's radius (50
# per level, seeds 962000-962049): easy 0.90 -> 0.88, medium 0.86 -> 0.90, hard 0.37 -> 0.56,
# extreme 0.10 -> 0.28 (the 10th percentile instead: 0.74 on medium, 0.59 on hard). With the
# annulus and the rings placed from the first cluster too, the counts got worse (150 easy and
# medium, 100 hard and extreme dev photos, found centre: exact 0.967 -> 0.960 and 0.727 ->
# 0.680; within max(1, 15 %) hard 0.32 -> 0.30, extreme 0.12 -> 0.10), so they keep this.
START_PERCENTILE = 20
# A crest counts on one circle from this fraction of the low hysteresis threshold (itself
# set from the photo's noise): a track must then persist over half the annulus, which is
# the evidence a single pixel threshold cannot give for faint cracks.
CREST_HEIGHT = 0.7
# Crests of a circle lower than this fraction of its median strong crest (one at least twice
# the low threshold) are the scene's or the noise's, not cracks. On the easy and medium dev
# photos, 95 % of the crests on true crossings were above 0.33 x the median, while half of
# the others were below 0.2 x.
PEAK_REL = 0.25
# Pieces of one crack track broken for up to LINK_GAP of the annulus's width, whose ends line
# up within LINK_PX [px of arc], are joined (a ring crossing the radial hides its crest).
LINK_GAP = 0.4
# Crests closer than CREST_SEP [px of arc] are one crack seen by two filter scales; a crest may
# drift by CREST_DRIFT [px of arc] from one circle to the next and stay one track.
CREST_SEP = 3.0
CREST_DRIFT = 1.0
LINK_PX = 4.0
# A crest within LOBE_PX [px of arc] of one LOBE_RATIO times stronger is the ridge filter's
# side lobe of that crack. (10 px cost more true crests of thin cracks beside thick ones than
# it removed lobes: on 40 easy dev photos 11 true crests lost against 4 at 5 px, for one more
# false crest kept.) The lobes have the other polarity, so the rule applies only where the
# crack map keeps both: in a one-polarity map it only dropped thin cracks a few px beside
# thick ones (150 easy dev photos, given centre: exact 0.927 with it, 0.953 without; medium
# and hard ones unchanged).
LOBE_PX = 5.0
LOBE_RATIO = 2.5
# The count is read where it holds over the widest range of radii (see _tracks), each
# track's count along the radius first cleared of blips shorter than PLATEAU_WIN circles.
# Read at a fixed circle (a quarter into the annulus, from the median over each track's inner
# half), a fork that opens near that circle made the count a coin toss: on the 150 easy dev
# photos (seeds 962000-962149, given centre) 0.873 were exact; read on the longest stretch,
# 0.920, and counting the crests rather than the band's runs, medium went from 0.653 to 0.693.
# Tried and left (session 27): where two counts each hold over a quarter of the width, the
# higher one read rather than the longer-held one (two cracks a few px apart are one crest
# on the inner circles and two further out). Of the easy photos the held-out sets' analysis
# missed (17 of 320, sets A-D, found centre) all but one were dense stars of 17-26 cracks
# read one or two short, and on the five looked at two crossings ran 2.6-4.5 px apart on the
# circle read. Simulated on each circle's crest totals (true centre; easy dev seeds
# 964000-964119 and 964240-964399, 280 photos) exact went from 269 to 274 (a fifth of the
# width: 276; a third: 272), medium exact 79 -> 78 of 120, hard unchanged. On the held-out
# sets (found centre) easy exact went 76 -> 78 (A), 75 -> 74 (B), 77 -> 76 (C), 75 -> 75
# (D; 1 gained, 1 lost) of 80: the higher count read further out was as often a crest too
# many (or a fork's) as two cracks parted. Medium within max(1, 15 %) 76 -> 77 on A, hard
# 32 -> 33 on A, otherwise no within figure moved, nor any false star.
PLATEAU_WIN = 5
# A thin crack 3-5 px beside a wide one of the same polarity has no crest of its own in the
# ridge: at every scale of the filter its curvature and the opposite curvature of its wide
# neighbour's shoulder cancel (easy dev photo 964258: a dark crack 0.34 Weber deep, 3.5 px
# from a wide one, with a strip of glass 0.25 lighter between them, has a fine ridge of 0.5
# floors). Of the easy dev photos counted one short (true centre), most were such pairs. The
# photo's own contrast along the circle still rises to a maximum on it, so in a one-polarity
# map a maximum of the contrast (of the cracks' sign) between CREST_SEP and SPLIT_PX [px of
# arc] from a crest is a crest too, where it stands above the strip between them by SPLIT_REL
# of that crest's depth (above the circle's median) and by SPLIT_NOISE noise sigmas. On the
# easy dev photos (seeds 964000-964119 and 964240-964399, 280) the exact count went from 269
# to 276 with the true centre and from 270 to 275 with the centre found; on the medium, hard
# and extreme ones (964000-964119) no count within max(1, 15 %) changed, nor any of the 400
# crack-free crops' answers but one (9 -> 10 false stars; rng 5000000+i, i = 936-1335). On the
# held-out sets A, B and C (benchmarks/photo_accuracy.py, found centre) easy exact went from
# 76, 75 and 77 to 77, 79 and 77 of 80 (8 gained, 3 lost; in 5 of the 11 the circle read
# moved, and its truth with it), and no within figure of another level moved, nor any false
# star. Tried and left: the same in maps of both polarities, each crest read against the
# contrast of its own sign (a maximum of the contrast and of its negative): on the medium dev
# photos (964000-964119, true centre) exact 79 -> 74 of 120, within max(1, 15 %) 108 -> 109.
SPLIT_PX = 6.0
SPLIT_REL = 0.2
SPLIT_NOISE = 6.0
# The count's interval also holds every count that lasts over HELD_SHARE of the annulus's
# width on its middle half (see _held_counts), not only those of stricter and looser track
# lengths. On 100 dev photos per level (found centre) the interval then held the truth on
# 1.00 of the easy ones (0.98 before) and 0.96 of the medium ones (0.90), with the same
# share of "count varies" warnings (0.00 and 0.03, from 0.02); hard ones unchanged (0.77).
# The counts on every circle of its middle half instead (blips a ring crossing leaves
# included): 1.00 and 0.96 too, but some easy stars of 6 got intervals up to 14.
HELD_SHARE = 0.1
# The interval also holds the counts with the crest floor (ridge_floor) this many times lower
# and higher: a count that hangs on the floor is in doubt. On dev photos (seeds 962000-962149,
# found centre) the interval held the truth on 0.79 of the 80 hard counts (0.68 before), 0.94
# of the 147 medium ones (0.92) and 0.67 of the 36 extreme ones (0.50), with the count itself
# unchanged; easy intervals stayed as they were (all held the truth, median width 0); the
# "count varies" warning came with 0.85 of the hard counts off by more than max(1, 15 %)
# (0.73) and with 0.47 of those within it (0.32). Given the true centre (80 per level): hard
# 0.75 (0.67), extreme 0.63 (0.58).
FLOOR_SPAN = (0.7, 1.4)
# And the count with the relative bar PEAK_REL at these values instead (0: no bar): where a
# few strong lines on the counting circles (text, a box, one lit crack) set the bar, faint
# cracks fall under it and the count hangs on that bar. Given a smooth photo's true centre,
# hard_962037 (12 faint cracks, a date stamp across the circles) was counted 3 with the
# interval (3, 3) and no warning. On 150 dev photos per level (seeds 962000-962149, true
# centre) no count changed; the interval held the truth on 0.655 of the extreme counts (0.599
# before) and 0.933 of the medium ones (0.927), and the counts with no warning were within
# max(1, 15 %) on 0.81 of the hard ones (0.78) and 0.29 of the extreme ones (0.20); easy
# ones unchanged. With the centre found, only the medium interval moved (0.939 -> 0.946).
PEAK_REL_SPAN = (0.0,)
# The path count (see _path_count): each sample's ridge in crest floors, capped at PATH_CAP,
# less one, summed along the best path through the annulus that turns by a row for PATH_TURN;
# the null turns each circle at random by up to PATH_NULL [px of arc] (PATH_DRAWS times); a
# crack is a crest of the excess over the null of at least PATH_MIN floors a circle, standing
# PATH_PROM of that above its neighbours. Where it and the crest count differ by more than
# max(PATH_FAR[0], PATH_FAR[1] x the path count), the path count is reported (the interval
# holds both). On the dev photos (seeds 962000-962059, true centre) the crest count alone was
# within max(1, 15 %) on 0.48 of the hard photos: it multiplies on busy scenes (gravel,
# grass, text: 75 for 10) and breaks up on faint cracks. The path count alone reached about
# 0.58 there but was exact less often on easy (0.88 against 0.97) and medium photos (0.58
# against 0.67), and it misses cracks that crowd (a dense star over a busy scene). Together:
# hard 0.483 -> 0.583, extreme 0.267 -> 0.317, easy (0.967 exact) and medium (0.667 exact,
# 0.983 within) as before; on seeds 962060-962119, not used to choose, hard 0.367 -> 0.467,
# extreme 0.250 -> 0.300, easy and medium unchanged; with the centre found (962000-962059)
# hard 0.450 -> 0.483, extreme 0.067 -> 0.117, easy and medium as before. Tried and left: a
# null that turns blocks of 8 circles together (keeping the clutter's short pieces whole):
# hard 0.550, extreme 0.233 (true centre, the first 60); a second null made without the
# cracks the first found: no count changed on 480 photos; the constants one at a time
# (PATH_MIN 0.25-0.35, PATH_PROM 0.3-1, PATH_TURN 1-3, PATH_CAP 1.5-3, PATH_NULL 15-60,
# PATH_FAR (1, 0.15)-(3, 0.35)): hard between 0.44 and 0.55 of 120 (0.47 for these; a
# simulation on the crack maps of the true-centre runs), within the noise.
# Tried and left (session 22, true centre, dev seeds 962420-962479: 60 hard and extreme, 40
# easy and medium photos): the path carried on past the annulus, as far as it gains, up to 2
# or 4 times its outer radius (faint cracks near the impact are often plain further out): the
# path count alone 0.43 -> 0.53 within max(1, 15 %) on hard, but exact on easy 0.88 -> 0.62,
# and the reported count hard 0.433 -> 0.467, medium 0.975 -> 0.950, extreme unchanged (the
# best path of a faint crack turns onto a strong neighbour's and sums its whole length, so
# the strong crack hides the faint ones beside it); crests kept by hysteresis along the
# tracks out to 2-3 times the annulus (seeded by tracks at the crest floor, grown at 0.4-1
# times it): hard 0.15-0.47 against 0.43; the mean ridge along straight lines of the polar
# image (slopes up to 6-14 rows) through the annulus or out to 3 times it, against the same
# turned null: hard 0.23-0.42; the crest count kept to crests where the path excess is at
# least 0-0.4: hard 0.38-0.47; crests kept where the ridge runs within 26-41 deg of the radius
# (93 % of the true crests do within 33 deg, 49 % of the others): hard 0.42-0.45, extreme
# 0.15-0.25; the paths taken one at a time, each blanked (+-3-5 px) before the next is
# sought, so that a strong crack cannot hide its neighbours, through the annulus or on to 3
# times it (PATH_MIN 0.2-0.45): the path count alone 0.30-0.52 on hard (0.43 as it is).
# Tried and left (session 23, the same photos and centres): a linear matched filter instead of
# the ridge (the Weber-contrast image resampled on circles, its second derivative across the
# rays at 1-1.5 px, averaged along them over 0.2-0.6 of the count radius, straight or slanted
# by up to 8 rows, the peaks of its magnitude counted above 4-12 robust sigmas of the circle,
# weak peaks beside a stronger one of the other sign dropped): within max(1, 15 %) on hard
# 0.03-0.32, on easy 0.28-1.0 (side lobes and slanted cracks split into several peaks); the
# crest floor at 0.4-2 times ridge_floor (all the hard photos sit at LOW_FLOOR): the crest
# count alone 0.23-0.40 on hard (0.38 at the floor as it is), and the median of the counts at
# three to five floors 0.33-0.42; the floor chosen per photo as the lowest at which circles
# turned at random give few tracks: no use, since the turned circles give many (21 tracks on
# an easy photo of 6: the links across gaps, LINK_GAP, chain scattered crests), yet with
# shorter links (LINK_GAP 0-0.2, LINK_PX 1-2) hard falls to 0.35-0.40 (0.43 as it is).
# A count of the crests where the crack map's skeleton holds fewer than two tracks through
# the annulus stands when the path count agrees with it (within PATH_FAR): the skeleton is
# seeded at the high hysteresis threshold, which faint cracks under a watermark or a busy
# strip of the scene may never reach, though their crests and paths are plain. Given the true
# centre, hard dev photo 962829 (14 cracks) was counted 1 (the crests gave 12); on 240 hard
# dev photos (seeds 962720-962959) within max(1, 15 %) went from 0.475 to 0.479 (3 counts
# changed, all from 1); with the centre found (360 photos, seeds 962840-962959) a hard count
# went from 9 to 5 (6 cracks) and an extreme photo of 18 turned down was counted 13, and on 200
# crack-free crops (rng 5000536-5000735) no answer changed.
# Looked at again (session 26, true centre, dev seeds 964000-964239, 240 photos a level, easy
# 964000-964119), the two counts as they stand, within max(1, 15 %) (easy: exact): the crest
# count alone hard 105, extreme 42, medium 218, easy 118 of 120; the path count alone 126, 58,
# 222 and 107; the rule as it is (PATH_FAR) 119, 55, 219 and 118. Other bars (simulated on
# those counts): (0, 0.1) gives 128, 58, 216 and 114, (1, 0.2) 126, 57, 214 and 118, (3, 0.2)
# 118, 52, 217 and 118: what hard gains, medium and easy lose, as before.
# Tried and left (session 26): a crossing kept only where the best path inwards from it, back
# to 1.5 times the crushed zone's radius, gathers more ridge than the same circles turned at
# random give (the excess of _path_count, read at the circle; within 2 rows), since a radial
# leaves the crushed zone while a letter's stroke or a pebble's edge on the circle does not.
# On the dev photos (seeds 964000-964239, true centre) within max(1, 15 %) went from 120 to
# 127 hard, 55 to 54 extreme, 219 to 221 medium (found centre 94 -> 97, 22 -> 22, 220 -> 222);
# but on sets A and B (found centre) hard 60 -> 61 of 160, extreme 18 -> 15, medium 150 -> 152,
# easy and false stars unchanged: it mostly took one crossing off a count (25 hard counts
# changed). A bar of 0.1 floors lost extreme dev photos (27 -> 22 of 120), 0.3 faint cracks.
# Tried and left (session 27): a lower cap with a lower bar (one at a time, above, each was
# within the noise). Capped at 1.4 floors, a sample adds as
# much whether it is just above the floor or far above it, so a path scores by how much of
# the annulus it keeps above the floor, not by how strong it is: a few bright pixels of a
# letter or a pebble no longer make a path, and a faint crack steady above the floor counts
# as a strong one does. Simulated on the dev photos' polar ridge (seeds 964000-964239, true
# centre), the path count alone within max(1, 15 %) on hard went from 127 of 240 (cap 2, bar
# 0.3) to 140 (cap 1.5, bar 0.2), 142 (1.25, 0.2), 143 (1.4, 0.2), 144 (1.25, 0.17; 1.35,
# 0.2), 135 (1.5, 0.25); a cap of 3, or bars of 0.4-0.5, lose. With the rule (PATH_FAR) as
# it is, 1.4 and 0.2 took hard from 119 to 132 (25 gained, 12 lost), extreme 58 to 66 (24,
# 16), medium 219 to 218 (0, 1); easy stayed at 118 of 120 exact. Tried and left with it: the
# bar raised where the null's own scatter is wide (2-4 robust sigmas): no change; the path
# carried on past the annulus (to 1.5, 2 or 3 times its outer radius: hard 90-130) or begun
# nearer the impact (at 0.5 or 0.75 times its inner radius: 125-140). With the centre found
# (benchmarks/photo_accuracy.py, 80 photos a level; 1.4 and 0.2 against 2 and 0.3), within
# max(1, 15 %): set A (seed 7450000) hard 0.400 -> 0.4375, extreme 0.1125 both, medium 0.95
# -> 0.9375, easy exact 0.95 both, false stars 2 of 72 both; set B (7560000) hard 0.35 ->
# 0.3625, extreme 0.1125 -> 0.1375, medium 0.925 and easy exact 0.9375 both, false stars 4 ->
# 5 of 72 (a crop of "immunohistochemistry" whose crest crossings all lay on one side, now
# counted 12 along paths all round); but set C (7670000) hard 0.3625 both (2 gained, 2
# lost), extreme 0.125 -> 0.075 (1 gained, 5 lost), medium 0.95 -> 0.9375, false stars 4 ->
# 5 (the same scene, the same way). What it lost were over-counts: the lower bar gives more
# path crests where the found centre is a little off, and the path count then differs enough
# from the crest count to be reported.
PATH_CAP = 2.0
PATH_TURN = 2.0
PATH_NULL = 30.0
PATH_DRAWS = 3
PATH_MIN = 0.3
PATH_PROM = 0.6
PATH_FAR = (2, 0.25)
# The counting annulus is brought in until its outer circle lies at least FIT_INSIDE inside the
# photo. Faint cracks start late in the crack map, so the crushed zone came out 2-3 times too
# wide on many extreme photos and the annulus left the photo ("counting circles outside": 13
# of 50 extreme dev photos). On 100 dev photos (found centre), extreme: found 0.53 -> 0.66,
# within max(1, 15 %) 0.16 -> 0.21; hard: 0.36 -> 0.38.
FIT_INSIDE = 0.8
# A ring stands apart from the crushed glass: between the crushed zone's measured edge and the
# ring, the cover (see _rings) must fall to RING_APART of the ring's own. The crushed zone's
# fine cracks reach a little beyond that edge, and their cover, fading outwards, was taken for
# a ring just outside it; and two rings closer than a twentieth of the photo were one (a
# fixed separation, where the band of +-7 % of the radius already tells two rings apart).
# With the true centre on 80 photos per level (seeds 963000-963079) the ring count was off on
# 15 easy and 16 medium photos before, 3 and 6 after (hard 46 -> 48, extreme 58 -> 58 of 76);
# on benchmarks/photo_accuracy.py's three sets (found centre) it is exact on 0.98-0.99 of the
# easy photos (0.79-0.88 before) and 0.83-0.90 of the medium ones (0.76-0.88), hard 0.14-0.31
# (0.14-0.33); calibrate_photos.py (seed 0) then fits ring_scale 1.13, ring_growth 1.58 and
# ring_scatter 0.24 (1.34, 1.64 and 0.32 before; the generator's 1, 1.6 and 0.05).
RING_APART = 0.3
# Oblique views: a pane seen at an angle is squashed along one direction of the photo, and its
# rings, circles round the impact, become ellipses of one shape: the long axis keeps the ring's
# radius, the short one is q times it. The band of +-7 % of the radius holds rings seen down to
# q of about 0.8; below, the rings are looked for on ellipses (_squash) where the ring pixels'
# radii on them fall SQUASH_GAIN times sharper together than on circles, with q between
# SQUASH_MIN (a view 60 deg from the pane's normal) and SQUASH_MAX. Session 32, dev seeds
# 964479-964508 squashed across x with cv2.resize, rings exact before -> after: easy at q 0.7
# 19 -> 29 of 30, at 0.6 16 -> 29; medium at 0.8 19 -> 22, 0.7 10 -> 16, 0.6 8 -> 14; at q 1
# and 0.9 the same. A bar of 1.5 changed the rings of 7 of the 360 medium to extreme dev photos
# and of 2 crops (one more false star): the ring pixels of unsquashed photos, clutter mostly,
# gain up to 2.2 (30 hard and 30 extreme ones). At 2.5, with q of 0.8 at most, no answer of the
# 880 one-impact dev photos and crops (seeds 964000-964119, their easy ones, i = 936-1335)
# changed. 4-9 ms on the busy 2 MP photos of benchmarks/photo_speed.py. Held out:
# benchmarks/photo_oblique.py; on benchmarks/photo_accuracy.py's first set one photo of 320
# changed: a coffee cup's rim behind the glass, an ellipse round the impact (gain 3.2), was
# taken for a ring (medium 7450026: 2 rings, the truth 1).
SQUASH_MIN = 0.5
SQUASH_MAX = 0.8
SQUASH_GAIN = 2.5
SQUASH_POINTS = 2000


@dataclasses.dataclass
class Counts:
    """Counts at working resolution (radii in working px)."""

    crushed_radius: float
    count_radii: np.ndarray
    count_values: np.ndarray
    n_radial: int
    interval: tuple[int, int]
    profile: list[tuple[float, int]]
    ring_radii: list[float]
    valid_fraction: float
    radial_mask: np.ndarray
    ring_mask: np.ndarray
    crossing_points: list[np.ndarray]
    warnings: list[str]
    count_radius: float = 0.0
    # The view's squash (see SQUASH_GAIN): the rings' short axis over their long one, and the
    # short axis's direction [rad, from x right towards y down].
    squash: tuple[float, float] = (1.0, 0.0)


def _circle(cx, cy, r, shape):
    """Sample positions (rows, cols) one pixel of arc apart and whether each is in the image."""
    n = max(16, int(2 * math.pi * r))
    t = np.linspace(0, 2 * math.pi, n, endpoint=False)
    x = cx + r * np.cos(t)
    y = cy + r * np.sin(t)
    xi = np.rint(x).astype(np.intp)
    yi = np.rint(y).astype(np.intp)
    ok = (xi >= 0) & (yi >= 0) & (xi < shape[1]) & (yi < shape[0])
    return yi.clip(0, shape[0] - 1), xi.clip(0, shape[1] - 1), ok, t


def _runs(hit: np.ndarray, max_run: int) -> tuple[int, np.ndarray]:
    """Circular runs of True in ``hit``: the number of runs not longer than ``max_run``
    samples, and the index of each counted run's middle."""
    if hit.all() or not hit.any():
        return 0, np.zeros(0, np.intp)
    shift = int(np.argmin(hit))  # start on a False so no run wraps
    h = np.roll(hit, -shift).astype(np.int8)
    edges = np.diff(np.r_[0, h, 0])
    starts = np.nonzero(edges == 1)[0]
    stops = np.nonzero(edges == -1)[0]
    keep = (stops - starts) <= max_run
    mids = ((starts + stops) // 2)[keep]
    return int(keep.sum()), (mids + shift) % len(hit)


def count_cracks(
    skeleton: np.ndarray,
    ux: np.ndarray,
    uy: np.ndarray,
    center: tuple[float, float],
    *,
    crushed_radius: float | None = None,
    ridge: np.ndarray | None = None,
    ridge_floor: float | None = None,
    lobes: bool = True,
    paths: bool = True,
    contrast: np.ndarray | None = None,
    noise: float = 0.0,
) -> Counts:
    """Count cracks on circles around ``center`` (x, y) [working px]; ``crushed_radius`` [px]
    overrides the measured crushed zone. With ``ridge`` (the continuous ridge strength) and
    ``ridge_floor`` (its low hysteresis threshold, same units) the radial count reads the
    crests of the ridge along the circles instead of the skeleton; ``lobes`` drops weak
    crests beside much stronger ones as their side lobes (for a crack map of both
    polarities); ``paths`` also counts along the cracks' paths (see PATH_FAR; with the
    ridge only). ``contrast`` (with the ridge, for a one-polarity crack map): the photo's
    Weber contrast signed so that its cracks are maxima, with its ``noise`` sigma; a thin
    crack beside a wide one, whose ridge has no crest of its own, is found in it (see
    SPLIT_PX)."""
    import cv2

    h, w = skeleton.shape
    cx, cy = center
    short = min(h, w)
    dx = np.arange(w) - cx  # a row and a column, broadcast (the same numbers as a grid)
    dy = (np.arange(h) - cy)[:, None]
    dist = np.hypot(dx, dy) + 1e-9
    cosr = np.abs(ux * dx + uy * dy) / dist
    k3 = np.ones((3, 3), np.uint8)
    radial = skeleton & (cosr >= RADIAL_COS)
    ring = skeleton & (cosr <= RING_COS)
    radial_d = cv2.dilate(radial.astype(np.uint8), k3)
    ring_d = cv2.dilate(ring.astype(np.uint8), k3).astype(bool)
    warnings: list[str] = []
    r_far = float(np.hypot(max(cx, w - cx), max(cy, h - cy)))

    # --- crushed zone: where the radials start -------------------------------------------
    # Inside the crushed zone the glass is a felt of fine cracks (or an opaque white disc):
    # the radials cannot be told apart there and emerge at its edge. So the edge is where the
    # long radial tracks of a wide band around the centre begin together (see
    # _first_cluster: others start later, after a gap, as branches, or where a faint crack
    # first shows). The counting annulus and the rings keep the older measure their constants
    # were chosen with, a low percentile of the inner ends (``start``).
    r_a = max(4.0, 0.02 * short)
    r_b = max(r_a + 10.0, 0.35 * short)
    closer = cv2.getStructuringElement(cv2.MORPH_RECT, (7, 1))
    crack_u8 = cv2.dilate(skeleton.astype(np.uint8), k3)
    if crushed_radius is None:
        pol, _ = _radial_polar(crack_u8, center, r_b)
        band = cv2.morphologyEx(pol[:, int(r_a):].astype(np.uint8), cv2.MORPH_CLOSE, closer)
        _, _, st, _ = cv2.connectedComponentsWithStats(band, connectivity=8)
        left = (st[1:, cv2.CC_STAT_LEFT] + r_a)[st[1:, cv2.CC_STAT_WIDTH] >= 0.05 * short]
        start = float(np.percentile(left, START_PERCENTILE)) if len(left) else 0.0
        crushed_radius = _first_cluster(left.astype(float)) if len(left) else 0.0
        if start >= 0.2 * short:
            warnings.append(
                "the radial cracks start far from the centre: no clear crushed zone edge "
                "(dense dicing, a busy scene or a wrong centre); the radial count is unreliable"
            )
    else:
        start = float(crushed_radius)

    # --- radial count: crack tracks through an annulus just outside the crushed zone -----
    # Far enough out that crowded radials are apart, close enough that few have branched.
    r_in = max(COUNT_GAP * start + 0.01 * short, r_a + 0.005 * short)
    r_out = 1.5 * r_in + 0.02 * short
    if FIT_INSIDE:
        # Circles that leave the photo cannot be counted on. Where the crushed zone's edge
        # puts them out of it (faint cracks start late in the crack map), they come in to the
        # largest that stay mostly inside.
        r_fit = _largest_inside(center, (h, w), FIT_INSIDE)
        if r_out > r_fit:
            r_new = max((r_fit - 0.02 * short) / 1.5, r_a + 0.005 * short)
            if r_new < r_in:
                r_in = r_new
                r_out = 1.5 * r_in + 0.02 * short
                warnings.append(
                    "the crushed zone's edge puts the counting circles outside the photo; they "
                    "were brought in to stay in it (the count is read nearer the impact)"
                )
    pol, ins = _radial_polar(crack_u8, center, r_out)
    n_theta = pol.shape[0]
    lo_c, hi_c = int(math.floor(r_in)), int(math.ceil(r_out))
    # A crack broken by a gap along its length (real cracks are broken lines) is one track.
    gap = max(3, int(round(0.15 * (hi_c - lo_c)))) | 1
    closer = cv2.getStructuringElement(cv2.MORPH_RECT, (gap, 1))
    link_rows = LINK_PX * n_theta / (2 * math.pi * max(0.5 * (r_in + r_out), 1.0))
    with_crests = ridge is not None and ridge_floor is not None

    pol_ridge = _ridge_polar(ridge, center, r_out, n_theta) if with_crests else None
    split = None
    if with_crests and contrast is not None:
        pol_c = _polar_linear(contrast, center, r_out, n_theta, replicate=True)
        split = [_contrast_peaks(pol_c[:, c], noise, n_theta / (2 * math.pi * max(c, 1)))
                 for c in range(lo_c, min(hi_c, pol_c.shape[1] - 1) + 1)]

    # The crests at the lowest floor the count reads them at, for all the floors.
    candidates = (_crest_candidates(pol_ridge, lo_c, hi_c, ridge_floor * min((1.0, *FLOOR_SPAN)))
                  if with_crests else None)

    def crest_band(floor, peak_rel=PEAK_REL):
        """The crests of the annulus at ``floor`` and their band, closed along the radius."""
        b, c = _peak_band(ridge, center, r_out, n_theta, lo_c, hi_c, floor, lobes=lobes,
                          peak_rel=peak_rel, split=split, candidates=candidates)
        return cv2.morphologyEx(b, cv2.MORPH_CLOSE, closer), c

    def path_count():
        """The count along the cracks' paths through the annulus (see _path_count)."""
        return _path_count(pol_ridge[:, lo_c:hi_c + 1], ridge_floor, col,
                           2 * math.pi * max(lo_c + col, 1) / n_theta)

    if with_crests:
        band, crests = crest_band(ridge_floor)
    else:
        band = cv2.morphologyEx(pol[:, lo_c:hi_c + 1].astype(np.uint8), cv2.MORPH_CLOSE, closer)
        crests = None
    valid = float(ins[:, lo_c:hi_c + 1].all(axis=1).mean())
    tracks, angles, col, totals = _tracks(band, 0.5, LINK_GAP, link_rows, crests=crests)
    supported, path = False, None
    if with_crests:
        # The crests refine a count that the crack map itself must support: without two
        # skeleton tracks through the annulus there is no star (a soft scene edge raises
        # faint crests too), unless the cracks' paths through the annulus give about as many
        # as the crests do (within PATH_FAR; see the note above PATH_CAP).
        skel = cv2.morphologyEx(pol[:, lo_c:hi_c + 1].astype(np.uint8), cv2.MORPH_CLOSE, closer)
        n_skel = _tracks(skel, 0.5)[0]
        supported = n_skel >= 2
        if not supported and tracks >= 2:
            path = path_count()
            n_p = path[0]
            supported = n_p >= 2 and abs(tracks - n_p) <= max(PATH_FAR[0], PATH_FAR[1] * n_p)
        if not supported:
            tracks, angles, totals = n_skel, angles[:n_skel], np.full(1, n_skel)
    n_lo = _tracks(band, 0.75, LINK_GAP, link_rows, crests=crests)[0]
    n_hi = _tracks(band, 0.3, LINK_GAP, link_rows, crests=crests)[0]
    # The interval also holds the counts that hold for a while on the middle half of the
    # annulus: a fork opening there, or two cracks that touch for a while, make either count
    # as likely.
    held = _held_counts(totals) + [tracks]
    if supported:
        # And the counts at a crest floor FLOOR_SPAN times lower and higher (where faint
        # cracks and clutter crests stand near the floor, the count hangs on it), and with the
        # relative bar PEAK_REL_SPAN.
        for f in FLOOR_SPAN:
            b, c = crest_band(f * ridge_floor)
            held.append(_tracks(b, 0.5, LINK_GAP, link_rows, crests=c)[0])
        for pr in PEAK_REL_SPAN:
            b, c = crest_band(ridge_floor, pr)
            held.append(_tracks(b, 0.5, LINK_GAP, link_rows, crests=c)[0])
    if paths and supported:
        # The count along the cracks' paths: where the scene is busy or the cracks faint, the
        # crests of single circles break up or multiply, but the ridge summed along a path
        # still tells a crack (see PATH_FAR).
        n_path, path_rows = path if path is not None else path_count()
        held.append(n_path)
        if abs(tracks - n_path) > max(PATH_FAR[0], PATH_FAR[1] * n_path):
            warnings.append(
                f"the crests of the counting circles give {tracks} cracks, their paths through "
                f"the annulus {n_path}: the path count is reported (a busy scene or faint "
                "cracks); check the overlay"
            )
            tracks = n_path
            angles = 2 * math.pi * path_rows / n_theta
    n_lo, n_hi = min(n_lo, min(held)), max(n_hi, max(held))
    scale_up = 1.0 / max(valid, 1e-6)
    if valid < 0.97:
        warnings.append(
            f"the counting circles leave the photo ({100 * (1 - valid):.0f}% of a turn outside); "
            "the radial count is scaled up from the visible part"
        )
    n_radial = int(math.floor(tracks * scale_up + 0.5))
    interval = (min(int(math.floor(n_lo * scale_up)), n_radial),
                max(int(math.ceil(n_hi * scale_up)), n_radial))
    # The count belongs to the circle it was read on (a count of cracks depends on the radius,
    # as they branch).
    count_radius = float(lo_c + col)
    count_radii = np.array([r_in, r_out])
    counts_arr = np.array([tracks, tracks], float)
    points = [np.c_[cx + count_radius * np.cos(angles), cy + count_radius * np.sin(angles)]]

    # --- crossing profile n(r) ----------------------------------------------------------
    profile = []
    max_run = 14
    radial_b = radial_d.astype(bool)
    for r in np.geomspace(r_in, max(r_in * 1.01, r_far), 24):
        yi, xi, ok, _ = _circle(cx, cy, r, (h, w))
        if ok.mean() < 0.5:
            break
        n, _ = _runs(radial_b[yi, xi] & ok, max_run)
        # Scaled up from the part of the circle inside the photo, as the radial count is.
        profile.append((float(r), int(round(n / ok.mean()))))

    # --- rings ------------------------------------------------------------------------
    squash = _squash(ring, cx, cy, 1.3 * start + 4, r_far)
    ring_radii = _rings(ring_d, cx, cy, start, r_far, squash=squash)
    return Counts(
        crushed_radius, count_radii, counts_arr, n_radial, interval, profile, ring_radii,
        valid, radial, ring, points, warnings, count_radius, squash,
    )


def _largest_inside(center, shape, share: float) -> float:
    """The largest radius [px] whose circle around ``center`` lies at least ``share`` inside
    an image of ``shape`` (rows, cols)."""
    h, w = shape
    cx, cy = center
    t = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    r = np.arange(2.0, math.hypot(h, w), 2.0)[:, None]
    x = cx + r * np.cos(t)
    y = cy + r * np.sin(t)
    inside = ((x >= 0) & (y >= 0) & (x < w) & (y < h)).mean(axis=1) >= share
    # the first circle that leaves the photo by more than the share ends the search
    n = len(r) if inside.all() else int(np.argmin(inside))
    return float(r[n - 1, 0]) if n > 0 else 1.0


def _polar(img: np.ndarray, center, r_max: float, n_theta: int, squash=(1.0, 0.0)):
    """``img`` resampled on circles: (n_theta, radius [1 px]) arrays of the values and of
    whether each sample lies inside the image. (``cv2.warpPolar`` leaves the samples outside
    the image undefined, so the maps are built here and read with a constant border.) With
    ``squash`` (q, phi), on ellipses instead, ``q`` times as wide along the direction ``phi``
    [rad] as across it; the radius is the long semi-axis."""
    import cv2

    n_r = int(math.ceil(r_max)) + 1
    h, w = img.shape[:2]
    t = (2 * np.pi / n_theta) * np.arange(n_theta, dtype=np.float32)
    r = np.arange(n_r, dtype=np.float32)
    q, phi = squash
    ex = q * np.cos(t) * math.cos(phi) - np.sin(t) * math.sin(phi)
    ey = q * np.cos(t) * math.sin(phi) + np.sin(t) * math.cos(phi)
    mx = (np.float32(center[0]) + ex[:, None] * r[None]).astype(np.float32)
    my = (np.float32(center[1]) + ey[:, None] * r[None]).astype(np.float32)
    pol = cv2.remap(img, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0
    ins = (mx > -0.5) & (my > -0.5) & (mx < w - 0.5) & (my < h - 0.5)
    return pol, ins


def _radial_polar(crack: np.ndarray, center, r_max: float):
    """The crack pixels on circles (rows: angle, about 1 px of arc at ``r_max``; columns:
    radius [px]) keeping only what runs along the radius: an opening with a short segment
    along the radius removes ring cracks, scene edges across the rays and specks, and needs
    no crack direction (unreliable where wide cracks crowd near the impact)."""
    import cv2

    n_theta = int(min(4096, max(360, math.ceil(2 * math.pi * r_max))))
    pol, ins = _polar(crack, center, r_max, n_theta)
    se = cv2.getStructuringElement(cv2.MORPH_RECT, (5, 1))
    return cv2.morphologyEx(pol.astype(np.uint8), cv2.MORPH_OPEN, se) > 0, ins


def _radial_opening(pol: np.ndarray, length: int = 5, max_slope: int = 2) -> np.ndarray:
    """Grey opening of a polar image (rows: angle, columns: radius) by short segments that run
    along the radius or slant by up to ``max_slope`` rows over their ``length`` columns (the
    largest of the openings): what runs outwards stays, even a thin crack at an angle to the
    radius (a straight segment along the radius would cut it), while rings and specks go."""
    import cv2

    best = None
    for slope in range(-max_slope, max_slope + 1):
        k = np.zeros((2 * abs(slope) + 1, length), np.uint8)
        for j in range(length):
            k[abs(slope) + int(round(slope * (j - (length - 1) / 2) / ((length - 1) / 2))), j] = 1
        out = cv2.morphologyEx(pol, cv2.MORPH_OPEN, k)
        best = out if best is None else np.maximum(best, out)
    return best


def _polar_linear(img: np.ndarray, center, r_out: float, n_theta: int, *,
                  replicate: bool = False) -> np.ndarray:
    """``img`` on circles around ``center`` out to ``r_out`` (rows: ``n_theta`` angles,
    columns: radius [1 px]), sampled bilinearly; outside the image 0, or with ``replicate``
    the nearest pixel's value."""
    import cv2

    n_r = int(math.ceil(r_out)) + 1
    t = (2 * np.pi / n_theta) * np.arange(n_theta, dtype=np.float32)
    r = np.arange(n_r, dtype=np.float32)
    mx = (np.float32(center[0]) + np.cos(t)[:, None] * r[None]).astype(np.float32)
    my = (np.float32(center[1]) + np.sin(t)[:, None] * r[None]).astype(np.float32)
    border = cv2.BORDER_REPLICATE if replicate else cv2.BORDER_CONSTANT
    return cv2.remap(img.astype(np.float32), mx, my, cv2.INTER_LINEAR, borderMode=border,
                     borderValue=0)


def _ridge_polar(ridge, center, r_out: float, n_theta: int) -> np.ndarray:
    """The ridge strength on circles around ``center`` out to ``r_out`` (rows: ``n_theta``
    angles, columns: radius [1 px]), sampled bilinearly and opened by the slanted radial
    segments of :func:`_radial_opening`."""
    return _radial_opening(_polar_linear(ridge, center, r_out, n_theta))


def _peak_band(ridge, center, r_out, n_theta, lo_c, hi_c, floor, *, lobes: bool = True,
               peak_rel: float = PEAK_REL, pol: np.ndarray | None = None,
               split: list | None = None, candidates: list | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Where the ridge crests cross each circle of the annulus: (n_theta, radius) masks of
    the peaks of the ridge strength along each circle, sampled bilinearly (a thin crack that
    the rounded samples of a skeleton step over still raises the profile) after the slanted
    radial opening of :func:`_radial_opening` (what runs outwards stays; rings and specks
    drop). Two cracks count as two when their crests are apart, however close their masks,
    which is where skeletons merge. ``pol`` is that opened polar ridge when already made
    (:func:`_ridge_polar`). ``split``: the maxima of the photo's signed contrast on each
    circle of the annulus (:func:`_contrast_peaks`), for the thin cracks beside wide ones
    that the ridge merges (see SPLIT_PX). ``candidates``: the crests of the annulus at a
    floor at most ``floor`` (:func:`_crest_candidates`), to read the crests at several floors
    off one search. Returns the band (the crests dilated by their drift, to follow as
    tracks) and the crests themselves (to count)."""
    import cv2

    if candidates is None:
        if pol is None:
            pol = _ridge_polar(ridge, center, r_out, n_theta)
        candidates = _crest_candidates(pol, lo_c, hi_c, floor)
    band = np.zeros((n_theta, hi_c - lo_c + 1), np.uint8)
    for j, (pk, hts, prom, rows_per_px) in enumerate(candidates):
        sel = (hts >= CREST_HEIGHT * floor) & (prom >= 0.5 * floor)
        pk, hts = pk[sel], hts[sel]
        strong = hts >= 2.0 * floor
        if strong.any():
            keep = hts >= peak_rel * _median(hts[strong])
            if lobes:
                # A filter's side lobe: a weak crest beside a much stronger one.
                near = np.abs(pk[:, None] - pk[None, :]) <= LOBE_PX * rows_per_px
                keep &= ~(near & (hts[None, :] > LOBE_RATIO * hts[:, None])).any(axis=1)
            pk, hts = pk[keep], hts[keep]
        pk = pk[(pk >= 0) & (pk < n_theta)]
        band[pk, j] = 1
        if split is not None and len(pk):
            band[_split_crests(split[min(j, len(split) - 1)], pk, rows_per_px), j] = 1
    # Let a crest drift by about a pixel of arc from one circle to the next (a curved crack, a
    # centre a pixel off) and stay one track.
    k = max(1, int(round(CREST_DRIFT * n_theta / (2 * math.pi * max(lo_c, 1)))))
    return cv2.dilate(band, np.ones((2 * k + 1, 1), np.uint8)), band.astype(bool)


def _crest_candidates(pol: np.ndarray, lo_c: int, hi_c: int, floor: float) -> list:
    """The crests of the opened polar ridge ``pol`` (:func:`_ridge_polar`) on each circle
    ``lo_c`` .. ``hi_c`` [px] at ``floor`` or above: per circle (rows, heights, prominences,
    rows per px of arc), with rows around the seam (the angle wraps round: rows below 0 and
    from n_theta on are the turn's other end) and prominences not yet thresholded. A crest
    that stands at a higher floor is among these with the same height and prominence (the
    maxima closer than CREST_SEP are settled tallest first, whatever the floor), so the
    crests at several floors are these with their heights and prominences thresholded (see
    :func:`_peak_band`)."""
    from scipy.signal import find_peaks

    n_theta, n_r = pol.shape
    pad = n_theta // 8
    out = []
    for c in range(lo_c, hi_c + 1):
        prof = pol[:, min(c, n_r - 1)]
        rows_per_px = n_theta / (2 * math.pi * max(c, 1))
        # Crests closer than CREST_SEP are one crack seen by two filter scales.
        ext = np.concatenate((prof[-pad:], prof, prof[:pad]))
        pk, pr = find_peaks(ext, height=CREST_HEIGHT * floor, prominence=(None, None),
                            distance=max(1, int(round(CREST_SEP * rows_per_px))))
        out.append((pk - pad, pr["peak_heights"], pr["prominences"], rows_per_px))
    return out


def _contrast_peaks(prof: np.ndarray, noise: float, rows_per_px: float):
    """The maxima of the photo's contrast ``prof`` along a circle (signed so that cracks are
    maxima; rows: angle, wrapping round) that stand SPLIT_NOISE ``noise`` sigmas above the
    lower ground on their sides within SPLIT_PX [px of arc]: (rows, their prominences, the
    profile, its median), for :func:`_split_crests`."""
    import warnings

    from scipy.signal import find_peaks

    n = len(prof)
    pad = n // 8
    ext = np.concatenate((prof[-pad:], prof, prof[:pad]))
    with warnings.catch_warnings():
        # A maximum on a flat stretch as wide as the window has no lower ground in it: its
        # prominence is 0 (so it is dropped), which find_peaks reports with a warning.
        warnings.filterwarnings("ignore", "some peaks have a prominence of 0", RuntimeWarning)
        pk, pr = find_peaks(ext, prominence=max(SPLIT_NOISE * noise, 1e-6),
                            wlen=2 * int(math.ceil(SPLIT_PX * rows_per_px)) + 1)
    pk = pk - pad
    inside = (pk >= 0) & (pk < n)
    return pk[inside], pr["prominences"][inside], prof, _median(prof)


def _split_crests(peaks, crests: np.ndarray, rows_per_px: float) -> np.ndarray:
    """The rows of a circle where the photo's contrast shows a crack beside one of the
    ridge's ``crests`` that the ridge merged into it (see SPLIT_PX): of the contrast's maxima
    ``peaks`` (:func:`_contrast_peaks`), those between CREST_SEP and SPLIT_PX [px of arc] from
    the nearest crest and with a prominence of at least SPLIT_REL of that crest's depth (its
    contrast over the circle's median)."""
    pk, prom, prof, median = peaks
    if not len(pk):
        return pk
    n = len(prof)
    apart = np.abs((pk[:, None] - crests[None, :] + n / 2) % n - n / 2)
    near = np.argmin(apart, axis=1)
    d = apart[np.arange(len(pk)), near]
    depth = prof[crests[near]] - median
    keep = ((d >= CREST_SEP * rows_per_px) & (d <= SPLIT_PX * rows_per_px) & (depth > 0)
            & (prom >= SPLIT_REL * depth))
    return pk[keep]


def _median(values: np.ndarray) -> float:
    """``np.median`` of a 1-D array (the same number), without its overhead on the few
    values of one circle's crests."""
    v = np.sort(values)
    n = len(v)
    return float(v[n // 2]) if n % 2 else float((v[n // 2 - 1] + v[n // 2]) / 2)


def _best_paths(s: np.ndarray, turn: float) -> np.ndarray:
    """The score of the best path through each sample of ``s`` (rows: angle, wrapping round;
    columns: radius) from its first column to its last, moving by at most one row from one
    column to the next at a cost of ``turn`` per move: the sum of ``s`` along the path."""
    def forward(a):
        f = np.empty_like(a)
        f[:, 0] = a[:, 0]
        side = np.empty_like(a[:, 0])
        for j in range(1, a.shape[1]):
            p = f[:, j - 1]
            # The better of the two neighbouring rows (the angle wraps round).
            np.maximum(p[:-2], p[2:], out=side[1:-1])
            side[0] = max(p[-1], p[1])
            side[-1] = max(p[-2], p[0])
            f[:, j] = a[:, j] + np.maximum(p, side - turn)
        return f

    return forward(s) + forward(s[:, ::-1])[:, ::-1] - s


def _path_count(pol: np.ndarray, floor: float, col: int, px_per_row: float
                ) -> tuple[int, np.ndarray]:
    """The cracks through the annulus counted along their paths: ``pol`` is the opened polar
    ridge of the annulus (rows: angle, columns: radius), ``floor`` the crest floor, ``col``
    the column to count on, ``px_per_row`` the arc [px] of one row there. Each sample's ridge
    (in floors, up to PATH_CAP, less one) is summed along the best path through the annulus
    (see _best_paths); the same sum over the annulus with each circle turned at random by up
    to PATH_NULL px of arc (a crack's samples scattered, the clutter around kept) says how
    much the clutter alone gives, and a crack is a crest of the excess on circle ``col`` of at
    least PATH_MIN floors a circle. Returns the count and the rows of the cracks."""
    from scipy.ndimage import uniform_filter1d
    from scipy.signal import find_peaks

    s = np.clip(pol / floor, 0.0, PATH_CAP).astype(np.float32) - np.float32(1.0)
    n_theta, width = s.shape
    best = _best_paths(s, PATH_TURN)[:, col]
    reach = max(2, int(round(PATH_NULL / px_per_row)))
    rng = np.random.default_rng(0)
    null = []
    for _ in range(PATH_DRAWS):
        shift = np.array([rng.integers(-reach, reach + 1) for _ in range(width)])
        turned = s[(np.arange(n_theta)[:, None] - shift[None, :]) % n_theta, np.arange(width)]
        null.append(_best_paths(turned, PATH_TURN)[:, col])
    excess = (best - uniform_filter1d(np.mean(null, axis=0), size=reach, mode="wrap")) / width
    pad = n_theta // 8
    ext = np.r_[excess[-pad:], excess, excess[:pad]]
    pk, _ = find_peaks(ext, height=PATH_MIN, prominence=PATH_PROM * PATH_MIN,
                       distance=max(1, int(round(CREST_SEP / px_per_row))))
    pk = pk - pad
    rows = np.unique(pk[(pk >= 0) & (pk < n_theta)])
    return len(rows), rows


def _tracks(band: np.ndarray, min_extent: float, link_gap: float = 0.0, link_rows: float = 0.0,
            crests: np.ndarray | None = None) -> tuple[int, np.ndarray, int, np.ndarray]:
    """Cracks through a polar band (rows: angle, columns: radius): the connected pieces that
    run across at least ``min_extent`` of its width. Each piece's crossings are counted on
    every circle (the rows of ``crests`` inside it when given, else its runs), and the count
    is the total on the longest stretch of circles where it does not change: a fork opening
    inside the band or two cracks touching for a while do not decide it. Returns the count,
    the angles [rad] of the counted crossings, the column the count was read on, and the
    total on every column."""
    import cv2

    n_theta, width = band.shape
    n, labels = cv2.connectedComponents(band, connectivity=8)
    if n <= 1:
        return 0, np.zeros(0), 0, np.zeros(width)
    # The band wraps around in angle: pieces cut by the 0/2pi seam are one.
    parent = np.arange(n)

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    top, bottom = labels[0], labels[-1]
    for a, b in zip(top[(top > 0) & (bottom > 0)], bottom[(top > 0) & (bottom > 0)]):
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb
    root = np.array([find(i) for i in range(n)])
    lab = root[labels]
    cols = np.broadcast_to(np.arange(width), lab.shape)
    on = lab > 0
    ids = lab[on]
    cmin = np.full(n, width, np.int64)
    cmax = np.full(n, -1, np.int64)
    np.minimum.at(cmin, ids, cols[on])
    np.maximum.at(cmax, ids, cols[on])
    if link_gap > 0:
        # A crack broken for a stretch (where a ring crosses it, the ring's crest runs along
        # the circle and hides the radial's) is one track: pieces that line up, one ending
        # where the next begins, are joined.
        rows_all = np.broadcast_to(np.arange(n_theta)[:, None], lab.shape)[on]
        for a, b in _lined_up(ids, rows_all, cols[on], cmin, cmax, n_theta, link_gap * width,
                              link_rows):
            ra, rb = find(a), find(b)
            if ra != rb:
                parent[ra] = rb
        root = np.array([find(i) for i in range(n)])
        lab = root[labels]
        on = lab > 0
        ids = lab[on]
        cmin = np.full(n, width, np.int64)
        cmax = np.full(n, -1, np.int64)
        np.minimum.at(cmin, ids, cols[on])
        np.maximum.at(cmax, ids, cols[on])
    long = np.nonzero((cmax - cmin + 1) >= min_extent * width)[0]
    long = long[long > 0]
    if not len(long):
        return 0, np.zeros(0), 0, np.zeros(width)

    def crossings(c, col):
        """How many times track ``c`` crosses circle ``col``, and the rows where."""
        hit = lab[:, col] == c
        if crests is None:
            return _runs(hit, n_theta)
        # The crests themselves, not the runs of the band: the band is dilated by the crests'
        # drift, which joins two crests 3-4 px apart (a fork that has just opened) into one
        # run. Crests in adjacent rows are one.
        rows = np.nonzero(hit & crests[:, col])[0]
        if len(rows) == 0:
            return 0, rows
        keep = np.r_[True, np.diff(rows) > 1]
        if len(rows) > 1 and (rows[0] + n_theta - rows[-1]) <= 1:
            keep[0] = False
        return int(keep.sum()), rows[keep]

    # How many times each track crosses each circle, all at once: a crossing is a run of rows
    # of one track (of its crests, when given) around the circle, so count where runs start.
    on_k = on if crests is None else on & crests
    start = on_k & ~(np.roll(on_k, 1, axis=0) & (np.roll(lab, 1, axis=0) == lab))
    per_col = np.bincount(lab[start] * width + cols[start], minlength=n * width).reshape(n, width)

    from scipy.ndimage import median_filter

    # Each track's crossings on every circle of the band (at least 1: a track is a crack even
    # where a gap hides it; before its inner end and after its outer end, its end values),
    # with blips shorter than PLATEAU_WIN circles (a flake touching it) removed; the count is
    # the total over the longest range of radii where it does not change, read in its middle.
    per = np.zeros((len(long), width))
    for i, c in enumerate(long):
        c0, c1 = int(cmin[c]), int(cmax[c])
        per[i, c0:c1 + 1] = np.maximum(per_col[c, c0:c1 + 1], 1)
        per[i, :c0] = per[i, c0]
        per[i, c1 + 1:] = per[i, c1]
    per = median_filter(per, size=(1, PLATEAU_WIN), mode="nearest")
    total = per.sum(axis=0)
    change = np.r_[0, np.nonzero(np.diff(total))[0] + 1, width]
    run = int(np.argmax(np.diff(change)))
    col = int((change[run] + change[run + 1] - 1) // 2)
    angles = []
    for c in long:
        # The crossing marks: on that circle, or on the nearest one where the track shows.
        c0, c1 = int(cmin[c]), int(cmax[c])
        shown = np.nonzero(per_col[c, c0:c1 + 1])[0]
        if len(shown):
            t = int(shown[np.argmin(np.abs(c0 + shown - col))])
            angles.extend((2 * math.pi * np.asarray(crossings(c, c0 + t)[1]) / n_theta).tolist())
    return int(total[col]), np.asarray(angles, float), col, total


def _lined_up(ids, rows, cols, cmin, cmax, n_theta: int, max_gap: float, link_rows: float):
    """The pairs (a, b) of pieces of a polar band (see _tracks) that line up: b begins at
    most ``max_gap`` columns after a ends (and after it), within ``link_rows`` rows (around
    the seam) of where a ends. ``ids``, ``rows``, ``cols``: each band pixel's piece and place;
    ``cmin``, ``cmax``: each piece's first and last column, by piece id. Where a piece begins
    or ends is its mean row on that column. In the order of a loop over a, then b, computed a
    block of a's at once (a busy scene's band holds a thousand pieces, a million pairs)."""
    n = len(cmin)
    pieces = np.unique(ids)
    first, last = cols == cmin[ids], cols == cmax[ids]
    begin = (np.bincount(ids[first], weights=rows[first], minlength=n)[pieces]
             / np.bincount(ids[first], minlength=n)[pieces])
    end = (np.bincount(ids[last], weights=rows[last], minlength=n)[pieces]
           / np.bincount(ids[last], minlength=n)[pieces])
    pairs = []
    for i in range(0, len(pieces), 512):  # a's in blocks: memory stays at a few MB
        a = slice(i, i + 512)
        gap = cmin[pieces][None, :] - cmax[pieces[a]][:, None]  # a piece after itself: <= 0
        d = np.abs((begin[None, :] - end[a, None] + n_theta / 2) % n_theta - n_theta / 2)
        ia, ib = np.nonzero((gap > 0) & (gap <= max_gap) & (d <= link_rows))
        pairs.extend(zip(pieces[i + ia].tolist(), pieces[ib].tolist()))
    return pairs


def _squash(ring, cx, cy, r_lo, r_hi) -> tuple[float, float]:
    """The view's squash (q, phi) (see _squash_search), or (1, 0) where it gains under
    SQUASH_GAIN."""
    gain, q, phi = _squash_search(ring, cx, cy, r_lo, r_hi)
    return (q, phi) if q <= SQUASH_MAX and gain >= SQUASH_GAIN else (1.0, 0.0)


def _squash_search(ring, cx, cy, r_lo, r_hi) -> tuple[float, float, float]:
    """``(gain, q, phi)``: the view's squash from the ring pixels ``ring`` (mask) between
    ``r_lo`` and ``r_hi`` [px] of the centre: the ellipses round it, ``q`` times as wide
    along the direction ``phi`` [rad] as across it, on which the pixels' radii (long
    semi-axes) fall together best, judged by the share of pixel pairs in one bin of 2 % of
    the radius (smoothed by a bin either side), and ``gain`` how much sharper they fall than
    on circles. Searched on a grid of q 0.05 and phi 10 deg up to just over SQUASH_MAX, then
    where the best comes near the bar, of 0.01 and 2 deg around it, with at most
    SQUASH_POINTS of the pixels (every k-th)."""
    ys, xs = np.nonzero(ring)
    if len(xs) < 50:
        return 1.0, 1.0, 0.0
    step = max(1, len(xs) // SQUASH_POINTS)
    dx = (xs[::step] - cx).astype(np.float32)
    dy = (ys[::step] - cy).astype(np.float32)
    lo, hi = math.log(max(r_lo, 2.0)), math.log(max(r_hi, r_lo + 4.0, 3.0))
    nb = int(math.ceil((hi - lo) / 0.02)) + 1

    def along_across(phis: np.ndarray):
        c, s = np.cos(phis)[:, None], np.sin(phis)[:, None]
        return (dx * c + dy * s) ** 2, (dy * c - dx * s) ** 2

    def sharpness(q: float, along: np.ndarray, across: np.ndarray) -> np.ndarray:
        # log of the long semi-axis, in bins
        b = (0.5 * np.log(np.maximum(along / (q * q) + across, 1e-6)) - lo) / 0.02
        ok = (b >= 0) & (b < nb - 1)
        rows = np.broadcast_to(np.arange(len(b))[:, None], b.shape)
        hist = np.bincount((rows[ok] * nb + b[ok].astype(int)), minlength=len(b) * nb)
        hist = hist.reshape(len(b), nb).astype(float)
        hist[:, 1:-1] = hist[:, :-2] + 2 * hist[:, 1:-1] + hist[:, 2:]
        return (hist ** 2).sum(1) / np.maximum(hist.sum(1), 1.0) ** 2

    circle = float(sharpness(1.0, *along_across(np.zeros(1)))[0])
    best = (circle, 1.0, 0.0)
    phis = np.radians(np.arange(0, 180, 10.0))
    aa = along_across(phis)
    for q in np.arange(SQUASH_MIN, SQUASH_MAX + 0.075, 0.05):
        v = sharpness(float(q), *aa)
        if v.max() > best[0]:
            best = (float(v.max()), float(q), float(phis[v.argmax()]))
    _, q0, phi0 = best
    # The finer grid only where the coarse one came near the bar.
    if q0 < 1 and best[0] >= 0.8 * SQUASH_GAIN * circle:
        phis = phi0 + np.radians(np.arange(-8, 9, 2.0))
        aa = along_across(phis)
        for q in np.arange(max(SQUASH_MIN, q0 - 0.04), q0 + 0.045, 0.01):
            v = sharpness(float(q), *aa)
            if v.max() > best[0]:
                best = (float(v.max()), float(q), float(phis[v.argmax()] % np.pi))
    value, q, phi = best
    return value / max(circle, 1e-12), round(q, 2), phi


def _held_counts(totals: np.ndarray) -> list[int]:
    """The counts that ``totals`` (the count on each circle of the annulus) keeps over at
    least HELD_SHARE of the annulus (and PLATEAU_WIN circles) somewhere in its middle half."""
    width = len(totals)
    change = np.r_[0, np.nonzero(np.diff(totals))[0] + 1, width]
    return [int(totals[a]) for a, b in zip(change[:-1], change[1:])
            if b - a >= max(PLATEAU_WIN, HELD_SHARE * width) and b > width // 4
            and a < 3 * width // 4]


def _rings(ring_d, cx, cy, r_crushed, r_far, *, tol=0.07, min_cover=0.3,
           squash=(1.0, 0.0)) -> list[float]:
    """Radii where ring pixels cover at least ``min_cover`` of the visible turn, each within a
    band of +-``tol`` of the radius (a slightly oblique view turns rings into ellipses), apart
    from the crushed zone (see RING_APART) and from each other by the band. With ``squash``
    (see _squash), on its ellipses: the radii are their long semi-axes."""
    from scipy.signal import find_peaks

    n_theta = 720
    q = squash[0]
    if q < 1:
        # The crushed zone's radius was measured over all directions, the long semi-axes
        # reach 1 / q as far as the short ones.
        r_crushed, r_far = 2 * r_crushed / (1 + q), r_far / q
    polar, inside = _polar(ring_d.astype(np.uint8), (cx, cy), max(8, r_far), n_theta, squash)
    n_r = polar.shape[1]
    cs = np.concatenate([np.zeros((n_theta, 1), np.int32), np.cumsum(polar, axis=1)], axis=1)
    r = np.arange(n_r)
    a = np.clip((r * (1 - tol)).astype(int) - 1, 0, n_r)
    b = np.clip((r * (1 + tol)).astype(int) + 2, 0, n_r)
    any_hit = (cs[:, b] - cs[:, a]) > 0
    vis = inside.mean(axis=0)
    cover = np.where(vis > 0.5, (any_hit & inside).sum(axis=0) / np.maximum(inside.sum(axis=0), 1), 0)
    full = cover.copy()
    cover[: int(1.3 * r_crushed + 4)] = 0
    peaks, _ = find_peaks(cover, height=min_cover, prominence=0.12, distance=3)
    out = []
    for p in peaks:
        if full[int(r_crushed):p].min(initial=1.0) > RING_APART * full[p]:
            continue  # the crushed zone's own cracks, fading outwards
        # Peaks closer than the band width are one ring seen twice.
        if out and p < out[-1] * (1 + 2 * tol):
            if cover[p] > cover[int(out[-1])]:
                out[-1] = float(p)
            continue
        out.append(float(p))
    return out


def _first_cluster(starts: np.ndarray) -> float:
    """The smallest radius [px] where many of the tracks that begin at ``starts`` [px] begin
    together: the first local maximum of their density (Gaussian kernel a tenth of their
    spread) that is at least half its highest. With fewer than three, the START_PERCENTILE."""
    if len(starts) < 3 or np.ptp(starts) <= 0:
        return float(np.percentile(starts, START_PERCENTILE))
    from scipy.stats import gaussian_kde

    kde = gaussian_kde(starts, bw_method=0.1)
    pad = 3.0 * math.sqrt(float(kde.covariance[0, 0]))  # a cluster at either end is a peak
    grid = np.linspace(starts.min() - pad, starts.max() + pad, 400)
    d = kde(grid)
    top = np.nonzero((d[1:-1] >= d[:-2]) & (d[1:-1] >= d[2:]) & (d[1:-1] >= 0.5 * d.max()))[0]
    return float(grid[top[0] + 1] if len(top) else grid[np.argmax(d)])

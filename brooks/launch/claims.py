"""The seed report's claims about its experiments (its sections 3.1-3.3 and 5, Figs. 5, 7, 12-15).

Each ``Claim`` names the scenario that re-runs the experiment, the metric of that run's
metrics.json that measures the claim, and the claim as a check on it (``OP VALUE [and OP
VALUE]``, as a scenario's ``[expect]``). ``brooks report`` (brooks.launch.report) sets each one
beside Brooks' figure; ``why`` says why Brooks differs where the check does not hold on purpose.
The scenarios themselves assert Brooks' behaviour (scenarios/*.toml).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Claim:
    """One claim of the seed report, how Brooks measures it, and why Brooks differs (if so)."""

    ref: str  # where the seed says it: section, figure
    text: str  # the claim, in the seed's words where short
    scenario: str  # scenarios/<scenario>.toml
    metric: str  # dotted metrics.json name
    check: str  # the claim as a check on that metric
    why: str = ""  # why Brooks differs (shown when the check does not hold)


SCENARIOS = (
    "avoid_head_on",
    "avoid_shallow",
    "avoid_corner",
    "follow_octagon_outside",
    "follow_octagon_inside",
    "follow_octagon_cone",
    "follow_octagon_cone_tuned",
    "follow_square_outside",
    "follow_square_inside",
    "follow_square_inside_cone",
    "wander_arena",
    "mapping_octagon",
    "architecture",
)
"""The seed experiments ``brooks report`` runs, in the report's order."""

SAFE = "The robot never comes within 0.10 m of an obstacle"
RAY_APEX = (
    "on MobileSim's single ray Brooks' follow holds 0.253 m from the walls at the corners, just "
    "outside avoid's 0.25 m proximity, so avoid never wins; on the default cone sonar it does "
    "(next row). The scenario asserts avoid_activations == 0 here."
)
CORNER_1 = (
    "Brooks loses the square at corner 1: the corner is too steep for the report's gains, as "
    "the report expected before its run surprised it. The seed's 'unexpected' turn is not "
    "reproduced on either sonar (cone: it turns to 90 deg, then veers off). The scenario "
    "asserts the loss at corner 1 (20-90 deg round the middle)."
)
CLAIMS = (
    Claim("3.1, 5.1", SAFE + " (head-on)", "avoid_head_on", "min_clearance_m", ">= 0.10"),
    Claim(
        "5.1, Fig. 12a",
        "A head-on obstacle is avoided by turning left",
        "avoid_head_on",
        "avoid_first_state",
        "== TURN_LEFT",
    ),
    Claim(
        "5.1, Fig. 12a",
        "... sharply, to the full heading of 135 deg",
        "avoid_head_on",
        "avoid_first_turn_deg",
        ">= 130",
        "Brooks' avoid asks for 135 deg but yields once nothing is within 0.25 m ahead "
        "(docs/behaviours.md): at a box face met square on that is after ~90 deg. The seed's "
        "ARIA action kept turning while it was called. The scenario asserts 80-135 deg.",
    ),
    Claim("3.1, 5.1", SAFE + " (shallow)", "avoid_shallow", "min_clearance_m", ">= 0.10"),
    Claim(
        "5.1, Fig. 12b",
        "An obstacle met at a shallow angle is avoided: it turns away (left)",
        "avoid_shallow",
        "avoid_first_turn_deg",
        "> 0",
    ),
    Claim("3.1, 5.1", SAFE + " (corner)", "avoid_corner", "min_clearance_m", ">= 0.10"),
    Claim(
        "5.1, Fig. 12c",
        "In a corner it turns sharply away from the first edge",
        "avoid_corner",
        "avoid_first_turn_deg",
        ">= 45",
    ),
    Claim(
        "5.1, Fig. 12c",
        "... then gradually away from the second edge",
        "avoid_corner",
        "avoid_second_turn_deg",
        "> 0 and < 45",
    ),
    Claim(
        "5.1, Fig. 12c",
        "A practical solution with no special case for corners: no contact",
        "avoid_corner",
        "collision_ticks",
        "== 0",
    ),
    Claim(
        "5.2, Fig. 5",
        "It follows the octagon from the outside (deg round its middle)",
        "follow_octagon_outside",
        "centre_orbit_deg",
        ">= 360",
    ),
    Claim(
        "5.2, Fig. 5",
        "... and from the inside",
        "follow_octagon_inside",
        "centre_orbit_deg",
        ">= 360",
    ),
    Claim(
        "3.2.2, Fig. 5",
        "It is past its set point (farther than 0.5 m) at all times: the "
        "share of follow ticks beyond it",
        "follow_octagon_outside",
        "follow_far_share",
        ">= 0.95",
        "Brooks counts the +-90 deg side transducers' echoes (at bearings up to ~107 deg), "
        "whose distance is the perpendicular one, so on a face it sits at the set point, not "
        "beyond; only the corners are taken wide (docs/behaviours.md).",
    ),
    Claim(
        "3.2.2",
        "The tuned gains give a smooth output (weave amplitude, m)",
        "follow_octagon_outside",
        "follow_weave_amp_m",
        "<= 0.06",
    ),
    Claim(
        "3.2.2",
        "... the same on the default cone sonar",
        "follow_octagon_cone",
        "follow_weave_amp_m",
        "<= 0.06",
        "the cone sonar's ~0.01 m range noise (MobileSim's ray: 0.5 mm), differenced by "
        "Kd = 1.3 deg/mm, weaves the path ~0.08 m at a ~1.2 m wavelength; the tuned follow "
        "(next row) takes two thirds of it out. The scenario asserts the weave.",
    ),
    Claim(
        "Brooks",
        "The tuned follow (smooth = 5, the report's gains) at least halves it",
        "follow_octagon_cone_tuned",
        "follow_weave_amp_m",
        "<= 0.042",
    ),
    Claim(
        "Brooks",
        "... with no loss of safety (least clearance, m; the report's: 0.245)",
        "follow_octagon_cone_tuned",
        "min_clearance_m",
        ">= 0.245",
    ),
    Claim(
        "5.2, Fig. 13",
        "Square, outside: the first corner is followed ('unexpected')",
        "follow_square_outside",
        "centre_orbit_deg",
        ">= 60",
        CORNER_1,
    ),
    Claim(
        "5.2, Fig. 13",
        "... the second corner: begun gently, then it veers off beyond 1 m",
        "follow_square_outside",
        "centre_orbit_deg",
        ">= 135 and < 270",
        "Brooks never reaches corner 2 (above).",
    ),
    Claim(
        "4.2, 5.2, Fig. 13",
        "Some corners of the square are too sharp: the square is lost (share of the run near it)",
        "follow_square_outside",
        "centre_inside_share",
        "< 0.5",
    ),
    Claim(
        "5.2, Fig. 13",
        "Following the inside of the square functions as intended",
        "follow_square_inside",
        "centre_orbit_deg",
        ">= 360",
    ),
    Claim(
        "5.2, Fig. 13",
        "... though it gets quite close to the edges during the corners "
        "(least clearance, m, against the 0.5 m set point)",
        "follow_square_inside",
        "min_clearance_m",
        "< 0.35",
    ),
    Claim(
        "5.2, Fig. 13",
        "Sharp turns at the apex: avoid kicking in (spells of avoid)",
        "follow_square_inside",
        "avoid_activations",
        ">= 1",
        RAY_APEX,
    ),
    Claim(
        "5.2, Fig. 13",
        "... on the cone sonar: avoid's spells begin only at the apexes (m "
        "from the middle; the sides are ~1.16 m from it)",
        "follow_square_inside_cone",
        "avoid_centre_dist_min_m",
        ">= 1.5",
    ),
    Claim(
        "3.3, Fig. 7",
        "Legs of 0.5-1.5 m (shortest, m, by odometry)",
        "wander_arena",
        "wander_leg_min_m",
        ">= 0.5",
    ),
    Claim("3.3, Fig. 7", "... (longest, m)", "wander_arena", "wander_leg_max_m", "<= 1.5"),
    Claim(
        "3.3, Fig. 7",
        "Turn angles 20-159 deg drawn (smallest)",
        "wander_arena",
        "wander_drawn_angle_min_deg",
        ">= 20",
    ),
    Claim("3.3, Fig. 7", "... (largest)", "wander_arena", "wander_drawn_angle_max_deg", "<= 159"),
    Claim(
        "3.3, Fig. 7",
        "A turn is complete at the drawn angle (worst error, deg)",
        "wander_arena",
        "wander_turn_err_max_deg",
        "<= 2.5",
    ),
    Claim(
        "3.3, Fig. 7",
        "Odd angles turn right, even left (share of turns that obey)",
        "wander_arena",
        "wander_parity_share",
        "== 1",
    ),
    Claim("3.1, 5.3", SAFE + " (wander)", "wander_arena", "min_clearance_m", ">= 0.10"),
    Claim(
        "5.4, Fig. 14",
        "The octagon is mapped: the robot keeps to it (share of the run)",
        "mapping_octagon",
        "centre_inside_share",
        ">= 0.95",
    ),
    Claim(
        "5.4, Fig. 14",
        "The map shows the outline correctly (median point error, m)",
        "mapping_octagon",
        "map_point_err_median_m",
        "<= 0.05",
    ),
    Claim(
        "5.4, Fig. 14",
        "The points are close enough that edges can be deduced (share of "
        "true wall length covered by extracted lines)",
        "mapping_octagon",
        "map_line_coverage",
        ">= 0.5",
    ),
    Claim(
        "5.5, Fig. 15",
        "All the behaviours work: it wanders (share of ticks)",
        "architecture",
        "behaviour_share.wander",
        "> 0",
    ),
    Claim("5.5, Fig. 15", "... follows edges", "architecture", "behaviour_share.follow", "> 0"),
    Claim(
        "5.5, Fig. 15",
        "... and, too close to a wall, avoids it by turning away sharply (largest turn, deg)",
        "architecture",
        "avoid_max_turn_deg",
        ">= 45",
    ),
    Claim("3.1, 5.5", SAFE + " (architecture)", "architecture", "min_clearance_m", ">= 0.10"),
    Claim(
        "5.5, Fig. 15b",
        "A fairly complete map, though corners and the obstacle's far sides "
        "are incomplete (line coverage)",
        "architecture",
        "map_line_coverage",
        ">= 0.5 and < 0.95",
        "Brooks' robot follows the enclosure for a whole lap (follow won 92 % of the ticks) "
        "and the cone sonar, 5 m in range, reaches all four sides of the box from its path, so "
        "the map covers nearly all the wall length; the seed's robot followed the wall round "
        "two corners only (its Fig. 15).",
    ),
)
"""Every claim of the seed's experiments, in the report's order."""

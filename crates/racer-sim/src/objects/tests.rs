use super::*;
use crate::track::LoadOptions;
use proptest::prelude::*;

fn wide() -> Track {
    Track::builtin("reInvent2019_wide", LoadOptions::default()).unwrap()
}

fn rng(seed: u64) -> Pcg64 {
    Pcg64::seed_from_u64(seed)
}

fn obstacles(count: usize, randomize: bool) -> ObstacleParams {
    ObstacleParams {
        count,
        randomize,
        ..ObstacleParams::default()
    }
}

fn bots(count: usize) -> BotParams {
    BotParams {
        count,
        randomize: false,
        ..BotParams::default()
    }
}

fn expected_linspace(n: usize, a: f64, b: f64) -> Vec<f64> {
    (0..n).map(|i| a + (b - a) * i as f64 / (n - 1) as f64).collect()
}

fn agent_at(pos: Vec2, yaw: f64) -> OrientedRect {
    OrientedRect::new(Pose { pos, yaw }, CAR_LENGTH, CAR_WIDTH)
}

#[test]
fn even_placement_alternates_lanes() {
    let t = wide();
    let l = t.length();
    let mut w = World::new(obstacles(4, false), BotParams::default());
    w.reset(&t, &mut rng(1));
    let want = expected_linspace(4, 2.0, l - 1.0);
    assert_eq!(w.objects().len(), 4);
    assert_eq!(w.lanes(), &[Lane::Inner, Lane::Outer, Lane::Inner, Lane::Outer]);
    for (i, o) in w.objects().iter().enumerate() {
        assert_eq!(o.kind, ObjectKind::Box);
        assert!((w.arc_positions()[i] - want[i]).abs() < 1e-9 * l);
        // The lane point nearest the centre point at d projects back to about d.
        let loc = t.locate(o.pose.pos);
        assert!(
            (loc.s - want[i]).abs() < 0.05,
            "obstacle {i}: s {} vs {}",
            loc.s,
            want[i]
        );
        // In its lane: a quarter of the track width from the centre, on the right side.
        assert!((loc.distance_from_center - 0.25 * loc.track_width).abs() < 0.03);
        assert_eq!(t.object_is_left_of_center(o.pose.pos), w.lanes()[i] == Lane::Inner);
        // Heading along the lane.
        let lane = w.lanes()[i].line(&t);
        let s = lane.project(o.pose.pos).s;
        assert!(crate::geometry::wrap_angle(o.pose.yaw - lane.heading_at(s)).abs() < 1e-9);
        assert_eq!(w.speed(i), 0.0);
        assert_eq!(w.heading(i), 0.0);
        assert_eq!(w.crash_footprints()[i].length, BOX_CRASH_LENGTH);
        assert_eq!(w.crash_footprints()[i].width, BOX_CRASH_WIDTH);
        assert_eq!((o.length, o.width, o.height), (BOX_LENGTH, BOX_WIDTH, BOX_HEIGHT));
    }
    // The same on the reversed direction: the inner lane is now on the right.
    let r = t.reversed();
    w.reset(&r, &mut rng(1));
    for (o, lane) in w.objects().iter().zip(w.lanes()) {
        assert!(r.on_road(o.pose.pos));
        assert_eq!(r.object_is_left_of_center(o.pose.pos), *lane == Lane::Outer);
    }
}

#[test]
fn randomised_placement_differs_per_episode_and_keeps_spacing() {
    let t = wide();
    let mut w = World::new(obstacles(3, true), BotParams::default());
    let mut r = rng(42);
    let mut layouts = Vec::new();
    for _ in 0..5 {
        w.reset(&t, &mut r);
        let d = w.arc_positions().to_vec();
        for pair in d.windows(2) {
            assert!(pair[1] - pair[0] >= 2.0 - 1e-9, "{d:?}");
        }
        assert!(d[0] >= 2.0 && d[2] <= t.length() - 1.0);
        for o in w.objects() {
            assert!(t.on_road(o.pose.pos));
        }
        layouts.push((d, w.lanes().to_vec()));
    }
    for i in 1..layouts.len() {
        assert_ne!(layouts[i].0, layouts[i - 1].0);
    }
    // Same seed, same layouts.
    let mut w2 = World::new(obstacles(3, true), BotParams::default());
    let mut r2 = rng(42);
    for (d, lanes) in &layouts {
        w2.reset(&t, &mut r2);
        assert_eq!(w2.arc_positions(), &d[..]);
        assert_eq!(w2.lanes(), &lanes[..]);
    }
}

#[test]
fn crowded_track_keeps_even_spacing() {
    // 20 obstacles at 2 m cannot fit on 16.6 m: the redraw intervals are empty, the even
    // spacing stays (ordered, closer than min_dist), nothing panics.
    let t = wide();
    let mut w = World::new(obstacles(20, true), BotParams::default());
    w.reset(&t, &mut rng(3));
    let want = expected_linspace(20, 2.0, t.length() - 1.0);
    for (a, b) in w.arc_positions().iter().zip(&want) {
        assert!((a - b).abs() < 1e-9);
    }
}

#[test]
fn user_positions_are_honoured() {
    let t = wide();
    let params = ObstacleParams {
        count: 7,
        positions: vec![(0.25, Lane::Inner), (0.6, Lane::Outer)],
        ..ObstacleParams::default()
    };
    let mut w = World::new(params, BotParams::default());
    w.reset(&t, &mut rng(5));
    assert_eq!(w.objects().len(), 2);
    assert_eq!(w.lanes(), &[Lane::Inner, Lane::Outer]);
    assert!((w.arc_positions()[0] - 0.25 * t.length()).abs() < 1e-12);
    assert!((w.arc_positions()[1] - 0.6 * t.length()).abs() < 1e-12);
    assert!(t.object_is_left_of_center(w.objects()[0].pose.pos));
    assert!(!t.object_is_left_of_center(w.objects()[1].pose.pos));
    assert_eq!(Lane::from_simapp(1), Some(Lane::Inner));
    assert_eq!(Lane::from_simapp(-1), Some(Lane::Outer));
    assert_eq!(Lane::from_simapp(0), None);
}

#[test]
fn nearest_object_along_wraps() {
    let t = wide();
    let l = t.length();
    let params = ObstacleParams {
        positions: vec![(0.5, Lane::Outer), (0.98, Lane::Inner)],
        ..ObstacleParams::default()
    };
    let mut w = World::new(params, BotParams::default());
    assert_eq!(w.nearest_object_along(&t, 0.0), None);
    w.reset(&t, &mut rng(0));
    let (d, lane) = w.nearest_object_along(&t, 0.5 * l - 0.5).unwrap();
    assert!((d - 0.5).abs() < 1e-9 && lane == Lane::Outer);
    let (d, lane) = w.nearest_object_along(&t, 0.1).unwrap();
    assert!((d + 0.02 * l + 0.1).abs() < 1e-9 && lane == Lane::Inner, "{d}");
    assert!(d.abs() < CLOSEST_OBJ_GAP);
}

#[test]
fn bots_advance_at_centreline_speed_along_their_lane() {
    let t = wide();
    let mut w = World::new(ObstacleParams::default(), bots(3));
    w.reset(&t, &mut rng(9));
    assert_eq!(w.num_bots(), 3);
    assert_eq!(w.lanes(), &[Lane::Inner, Lane::Outer, Lane::Inner]);
    let d0 = w.arc_positions().to_vec();
    let s0: Vec<f64> = w.objects().iter().map(|o| t.locate(o.pose.pos).s).collect();
    let dt = 20.0;
    w.advance(&t, dt);
    for (i, o) in w.objects().iter().enumerate() {
        let want = 0.2 * dt;
        let arc = (w.arc_positions()[i] - d0[i]).rem_euclid(t.length());
        assert!((arc - want).abs() < 1e-9);
        let moved = (t.locate(o.pose.pos).s - s0[i]).rem_euclid(t.length());
        assert!((moved - want).abs() < 0.01 * want, "bot {i}: moved {moved} vs {want}");
        assert_eq!(w.speed(i), 0.2);
        assert_eq!(o.kind, ObjectKind::BotCar);
    }
    // Heading follows the lane: along the direction of motion, close to the lane tangent, and
    // the bot stays on its lane line.
    for step in 0..200 {
        let time = 0.5 * step as f64;
        w.advance(&t, time);
        let before: Vec<Pose> = w.objects().iter().map(|o| o.pose).collect();
        w.advance(&t, time + 0.05);
        for (i, o) in w.objects().iter().enumerate() {
            let motion = (o.pose.pos - before[i].pos).angle();
            assert!(
                crate::geometry::wrap_angle(motion - o.pose.yaw).abs() < 0.03,
                "bot {i} t {time}"
            );
            assert_eq!(w.heading(i), o.pose.yaw);
            let lane = w.lanes()[i].line(&t);
            let proj = lane.project(o.pose.pos);
            assert!(proj.dist < 0.03, "bot {i} off its lane by {}", proj.dist);
            assert!(crate::geometry::wrap_angle(o.pose.yaw - lane.heading_at(proj.s)).abs() < 0.35);
        }
    }
}

#[test]
fn objects_speed_and_heading_rules_with_mixed_objects() {
    let t = wide();
    let mut w = World::new(obstacles(2, false), bots(1));
    w.reset(&t, &mut rng(2));
    assert_eq!(w.num_obstacles(), 2);
    assert_eq!(w.speeds(), &[0.2, 0.2, 0.2]);
    for i in 0..3 {
        assert_eq!(w.headings()[i], w.objects()[i].pose.yaw);
    }
    assert_eq!(w.objects()[2].kind, ObjectKind::BotCar);
    assert_eq!(w.speed(99), 0.0);
}

/// The bot's arc position and an agent rectangle overlapping it, `ahead` metres ahead of it
/// along the centreline.
fn agent_near_bot(t: &Track, w: &World, i: usize, ahead: f64) -> (OrientedRect, f64) {
    let d = w.arc_positions()[i];
    let s = d + ahead;
    let lane = w.lanes()[i].line(t);
    let ls = lane.project(t.center().point_at(s)).s;
    (
        agent_at(lane.point_at(ls), lane.heading_at(ls)),
        s.rem_euclid(t.length()),
    )
}

#[test]
fn bot_hitting_agent_from_behind_pauses_it() {
    let t = wide();
    let mut w = World::new(ObstacleParams::default(), bots(1));
    w.reset(&t, &mut rng(4));
    w.advance(&t, 5.0);
    let d_hit = w.arc_positions()[0];
    // The agent 0.2 m ahead of the bot: the bot ran into it.
    let (agent, agent_s) = agent_near_bot(&t, &w, 0, 0.2);
    let c = w.check_collision(&t, &agent, agent_s, 5.0);
    assert_eq!(c, Collision::HitFromBehind { bot: 0 });
    assert!(w.is_paused(0, 5.5));
    // Frozen for PENALTY_SECONDS…
    for time in [5.5, 6.0, 6.99] {
        w.advance(&t, time);
        assert_eq!(w.arc_positions()[0], d_hit, "t {time}");
    }
    // …a second hit during the pause does not extend it…
    assert_eq!(
        w.check_collision(&t, &agent, agent_s, 6.5),
        Collision::HitFromBehind { bot: 0 }
    );
    // …then it moves on, 2 s behind schedule.
    w.advance(&t, 9.0);
    assert!(!w.is_paused(0, 9.0));
    let want = (d_hit + 0.2 * 2.0).rem_euclid(t.length());
    assert!((w.arc_positions()[0] - want).abs() < 1e-9);
}

#[test]
fn agent_hitting_bot_from_behind_is_a_crash() {
    let t = wide();
    let far_box = ObstacleParams {
        positions: vec![(0.5, Lane::Inner)],
        ..ObstacleParams::default()
    };
    let mut w = World::new(far_box, bots(1));
    w.reset(&t, &mut rng(4));
    w.advance(&t, 3.0);
    let (agent, agent_s) = agent_near_bot(&t, &w, 1, -0.2);
    assert_eq!(
        w.check_collision(&t, &agent, agent_s, 3.0),
        Collision::Crashed { object: 1 }
    );
    assert!(!w.is_paused(1, 3.1));
    // Far away: nothing.
    let (agent, agent_s) = agent_near_bot(&t, &w, 1, 3.0);
    assert_eq!(w.check_collision(&t, &agent, agent_s, 3.0), Collision::None);
}

#[test]
fn lane_change_moves_the_bot_across_over_the_distance() {
    let t = wide();
    let params = BotParams {
        lane_change: true,
        lower_lane_change_time: 3.0,
        upper_lane_change_time: 3.0,
        lane_change_distance: 1.0,
        ..bots(1)
    };
    let mut w = World::new(ObstacleParams::default(), params);
    w.reset(&t, &mut rng(6));
    let dist_to = |w: &World, lane: Lane| lane.line(&t).project(w.objects()[0].pose.pos).dist;
    // Until t = 3 s the bot is on the inner lane.
    for time in [0.0, 1.0, 2.99] {
        w.advance(&t, time);
        assert!(dist_to(&w, Lane::Inner) < 0.03);
    }
    // Then it crosses over 1.0 m of arc = 5 s at 0.2 m/s, monotonically.
    let mut prev = f64::INFINITY;
    for k in 0..=50 {
        let time = 3.0 + 0.1 * k as f64;
        w.advance(&t, time);
        let d = dist_to(&w, Lane::Outer);
        assert!(d <= prev + 1e-3, "t {time}: {d} after {prev}");
        prev = d;
        if k == 25 {
            // Halfway: about on the centreline, and counted in the target lane.
            assert!(t.locate(w.objects()[0].pose.pos).distance_from_center < 0.05);
            assert_eq!(w.lanes()[0], Lane::Outer);
        }
    }
    // On the outer lane at t = 8 s and after, until the next change at 11 s.
    for time in [8.0, 9.0, 10.99] {
        w.advance(&t, time);
        assert!(dist_to(&w, Lane::Outer) < 0.03, "t {time}");
        assert_eq!(w.lanes()[0], Lane::Outer);
    }
    w.advance(&t, 16.0);
    assert!(dist_to(&w, Lane::Inner) < 0.03);
}

#[test]
fn box_collisions_are_exact() {
    let t = wide();
    let params = ObstacleParams {
        positions: vec![(0.3, Lane::Inner)],
        ..ObstacleParams::default()
    };
    let mut w = World::new(params, BotParams::default());
    w.reset(&t, &mut rng(0));
    let b = w.crash_footprints()[0];
    let s = w.arc_positions()[0];
    let fwd = b.pose.forward();
    // Overlapping: centred on the box.
    assert_eq!(
        w.check_collision(&t, &agent_at(b.pose.pos, b.pose.yaw), s, 0.0),
        Collision::Crashed { object: 0 }
    );
    // Nose 5 mm short of the buffered footprint: a near miss.
    let gap = 0.005;
    let behind = b.pose.pos - fwd * (0.5 * BOX_CRASH_LENGTH + 0.5 * CAR_LENGTH + gap);
    assert_eq!(
        w.check_collision(&t, &agent_at(behind, b.pose.yaw), s, 0.0),
        Collision::None
    );
    let behind = b.pose.pos - fwd * (0.5 * BOX_CRASH_LENGTH + 0.5 * CAR_LENGTH - gap);
    assert_eq!(
        w.check_collision(&t, &agent_at(behind, b.pose.yaw), s, 0.0),
        Collision::Crashed { object: 0 }
    );
    // The box's corner pokes 2 cm into the agent's side, no agent corner inside the box: the
    // simapp's one-sided corner test misses it, the exact test does not.
    let corner = b.corners()[0];
    let out = (corner - b.pose.pos) * (1.0 / (corner - b.pose.pos).norm());
    let agent = agent_at(corner + out * (0.5 * CAR_WIDTH - 0.02), out.perp().angle());
    assert!(agent.corners().iter().all(|p| !b.contains(*p)));
    assert!(agent.contains(corner));
    assert_eq!(w.check_collision(&t, &agent, s, 0.0), Collision::Crashed { object: 0 });
}

#[test]
fn validation_rejects_impossible_values() {
    assert!(ObstacleParams::default().validate().is_ok());
    assert!(BotParams::default().validate().is_ok());
    let bad_obstacles = [
        ObstacleParams {
            min_distance: -1.0,
            ..ObstacleParams::default()
        },
        ObstacleParams {
            positions: vec![(1.0, Lane::Inner)],
            ..ObstacleParams::default()
        },
        ObstacleParams {
            positions: vec![(f64::NAN, Lane::Inner)],
            ..ObstacleParams::default()
        },
    ];
    for p in bad_obstacles {
        assert!(p.validate().is_err(), "{p:?}");
    }
    let bad_bots = [
        BotParams {
            speed: -0.1,
            ..BotParams::default()
        },
        BotParams {
            lower_lane_change_time: 6.0,
            ..BotParams::default()
        },
        BotParams {
            penalty_seconds: f64::INFINITY,
            ..BotParams::default()
        },
        BotParams {
            lane_change_distance: -1.0,
            ..BotParams::default()
        },
    ];
    for p in bad_bots {
        assert!(p.validate().is_err(), "{p:?}");
    }
}

#[test]
fn degenerate_settings_do_not_panic() {
    let t = wide();
    let params = BotParams {
        count: 2,
        speed: 0.0,
        lane_change: true,
        lower_lane_change_time: 0.0,
        upper_lane_change_time: 0.0,
        lane_change_distance: 0.0,
        penalty_seconds: 0.0,
        ..BotParams::default()
    };
    let mut w = World::new(obstacles(1, true), params);
    w.reset(&t, &mut rng(1));
    w.advance(&t, 100.0);
    let params = BotParams {
        count: 1,
        lane_change: true,
        lower_lane_change_time: 0.0,
        upper_lane_change_time: 0.0,
        lane_change_distance: 0.0,
        ..BotParams::default()
    };
    let mut w = World::new(ObstacleParams::default(), params);
    w.reset(&t, &mut rng(1));
    w.advance(&t, 100.0);
    assert!(w.objects()[0].pose.pos.is_finite());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn placement_is_always_on_road(seed in 0u64..1_000_000, n in 1usize..7, reversed in any::<bool>()) {
        let t = if reversed { wide().reversed() } else { wide() };
        let mut w = World::new(obstacles(n, true), BotParams { count: 2, ..BotParams::default() });
        let mut r = rng(seed);
        w.reset(&t, &mut r);
        for o in w.objects() {
            prop_assert!(t.on_road(o.pose.pos));
            for c in o.footprint().corners() {
                prop_assert!(t.on_road(c), "corner {:?} of {:?} off the road", c, o);
            }
        }
        let d = &w.arc_positions()[..n];
        for pair in d.windows(2) {
            prop_assert!(pair[1] - pair[0] >= 2.0 - 1e-9);
        }
    }

    #[test]
    fn bots_stay_on_road(seed in 0u64..1_000_000, time in 0.0..200.0f64) {
        let t = wide();
        let params = BotParams { count: 3, lane_change: true, ..BotParams::default() };
        let mut w = World::new(ObstacleParams::default(), params);
        w.reset(&t, &mut rng(seed));
        w.advance(&t, time);
        for o in w.objects() {
            prop_assert!(t.on_road(o.pose.pos));
            prop_assert!(o.pose.yaw.is_finite());
        }
    }
}

proptest! {
    #[test]
    fn fast_overlap_equals_exact(
        ax in -1.0..1.0f64, ay in -1.0..1.0f64, ayaw in -3.2..3.2f64,
        bx in -1.0..1.0f64, by in -1.0..1.0f64, byaw in -3.2..3.2f64,
    ) {
        let a = agent_at(Vec2::new(ax, ay), ayaw);
        let b = OrientedRect::new(Pose::new(bx, by, byaw), BOX_CRASH_LENGTH, BOX_CRASH_WIDTH);
        prop_assert_eq!(overlaps_fast(&a, &b), a.overlaps(&b));
    }
}

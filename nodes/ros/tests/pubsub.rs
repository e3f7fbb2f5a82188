//! Two nodes in separate DDS participants on a private domain: typed publish/subscribe,
//! and a transient-local topic reaching a subscription that joins late.

use std::time::Duration;

use v2x_msgs::builtin_interfaces::Time;
use v2x_msgs::geometry_msgs::Point;
use v2x_msgs::msg::{IntersectionMap, Route, VehicleState, VehicleStateArray};
use v2x_msgs::std_msgs::Header;
use v2x_ros::{context_on_domain, topics, Topic, V2xNode};

const TIMEOUT: Duration = Duration::from_secs(20);

/// A domain id of its own for this test process, so concurrent runs do not mix.
fn private_domain(offset: u16) -> u16 {
    150 + ((std::process::id() as u16)
        .wrapping_mul(7)
        .wrapping_add(offset))
        % 80
}

fn node(domain: u16, name: &str) -> V2xNode {
    let ctx = context_on_domain(domain).unwrap();
    V2xNode::with_context(&ctx, "/v2x_test", name).unwrap()
}

fn states(step: u32) -> VehicleStateArray {
    VehicleStateArray {
        header: Header {
            stamp: Time {
                sec: 3,
                nanosec: step * 1000,
            },
            frame_id: "map".into(),
        },
        step,
        vehicles: vec![
            VehicleState {
                id: "cav1".into(),
                x: -2.0,
                y: -60.5,
                vy: 8.4,
                speed: 8.4,
                ..Default::default()
            },
            VehicleState {
                id: "cav2".into(),
                x: 60.0,
                y: 2.0,
                crashed: true,
                ..Default::default()
            },
        ],
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn states_flow_between_participants_and_the_map_reaches_a_late_joiner() {
    let domain = private_domain(0);
    // Own names on the private domain, with the real topics' types and QoS.
    let states_topic: Topic<VehicleStateArray> = topics::VEHICLE_STATES.renamed("/v2x_test/states");
    let map_topic: Topic<IntersectionMap> = topics::MAP.renamed("/v2x_test/map");

    let mut talker = node(domain, "talker");
    let states_pub = talker.publisher(&states_topic).unwrap();
    let map_pub = talker.publisher(&map_topic).unwrap();
    talker.start_spinner().unwrap();

    let map = IntersectionMap {
        header: Header {
            frame_id: "map".into(),
            ..Default::default()
        },
        lane_width: 4.0,
        box_half_size: 11.0,
        speed_limit: 10.0,
        sample_spacing: 0.5,
        routes: vec![Route {
            id: "s:left".into(),
            turn: Route::TURN_LEFT,
            points: vec![
                Point {
                    x: 2.0,
                    y: -111.0,
                    z: 0.0,
                },
                Point {
                    x: 2.0,
                    y: -11.0,
                    z: 0.0,
                },
            ],
            stop_line_s: 100.0,
            box_exit_s: 120.4,
            ..Default::default()
        }],
    };
    // Published before any subscription exists: only transient local can deliver it.
    map_pub.publish(map.clone()).unwrap();

    let mut listener = node(domain, "listener");
    let states_sub = listener.subscription(&states_topic).unwrap();
    let map_sub = listener.subscription(&map_topic).unwrap();
    listener.start_spinner().unwrap();

    let got_map = tokio::time::timeout(TIMEOUT, map_sub.recv())
        .await
        .expect("map in time")
        .unwrap();
    assert_eq!(got_map, map);

    tokio::time::timeout(TIMEOUT, states_pub.wait_for_subscription(&talker))
        .await
        .expect("matched");
    for step in 0..5 {
        states_pub.publish(states(step)).unwrap();
    }
    for step in 0..5 {
        let got = tokio::time::timeout(TIMEOUT, states_sub.recv())
            .await
            .expect("states in time")
            .unwrap();
        assert_eq!(got, states(step), "reliable and in order");
    }
    assert!(states_sub.try_recv().unwrap().is_none());

    drop((states_pub, map_pub, states_sub, map_sub));
    talker.shutdown().await;
    listener.shutdown().await;
}

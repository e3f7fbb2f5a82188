use super::*;
use crate::msg::{PairDecision, VehicleState, VehicleStateArray};

struct RoundTrip(Vec<&'static str>);

impl MessageVisitor for RoundTrip {
    fn visit<M: RosMessage>(&mut self) {
        let value = M::default();
        let bytes = to_cdr(&value).unwrap();
        assert_eq!(from_cdr::<M>(&bytes).unwrap(), value, "{}", M::TYPE_NAME);
        assert_eq!(M::TYPE_NAME, format!("{}/msg/{}", M::PACKAGE, M::NAME));
        self.0.push(M::TYPE_NAME);
    }
}

#[test]
fn every_type_is_visited_once_and_round_trips() {
    let mut visitor = RoundTrip(Vec::new());
    visit_all(&mut visitor);
    assert_eq!(visitor.0, ALL_TYPE_NAMES);

    // Every .msg of the interface package has a type, and nothing else is in `msg`.
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../v2x_msgs/msg");
    let mut files: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter_map(|f| f.strip_suffix(".msg").map(|s| format!("v2x_msgs/msg/{s}")))
        .collect();
    files.sort();
    let ours: Vec<&str> = ALL_TYPE_NAMES
        .iter()
        .copied()
        .filter(|t| t.starts_with("v2x_msgs/"))
        .collect();
    assert_eq!(ours, files);
}

#[test]
fn cdr_bytes_follow_the_spec() {
    let m = PairDecision {
        first: "a".into(),
        second: "bc".into(),
    };
    // header | len 2 | "a\0" | 2 padding | len 3 | "bc\0"
    let want = [
        0, 1, 0, 0, 2, 0, 0, 0, b'a', 0, 0, 0, 3, 0, 0, 0, b'b', b'c', 0,
    ];
    assert_eq!(to_cdr(&m).unwrap(), want);

    // float64 fields align to 8 bytes from the start of the payload.
    let s = VehicleState {
        id: "v".into(),
        x: 1.0,
        ..Default::default()
    };
    let bytes = to_cdr(&s).unwrap();
    assert_eq!(&bytes[4..12], &[2, 0, 0, 0, b'v', 0, 0, 0]);
    assert_eq!(&bytes[12..20], &1.0f64.to_le_bytes());
}

#[test]
fn from_cdr_rejects_bad_buffers() {
    let good = to_cdr(&PairDecision {
        first: "a".into(),
        second: "b".into(),
    })
    .unwrap();
    assert!(matches!(
        from_cdr::<PairDecision>(&good[..3]),
        Err(CdrError::TooShort(3))
    ));
    let mut foreign = good.clone();
    foreign[1] = 0x07;
    assert!(matches!(
        from_cdr::<PairDecision>(&foreign),
        Err(CdrError::UnsupportedEncapsulation([0, 7]))
    ));
    assert!(matches!(
        from_cdr::<PairDecision>(&good[..good.len() - 3]),
        Err(CdrError::Decode { .. })
    ));
    let mut padded = good.clone();
    padded.extend([0, 0, 0]);
    assert!(from_cdr::<PairDecision>(&padded).is_ok());
    padded.extend([0; 5]);
    assert!(matches!(
        from_cdr::<PairDecision>(&padded),
        Err(CdrError::TrailingBytes { extra: 8, .. })
    ));
}

#[test]
fn big_endian_input_decodes() {
    // header CDR_BE | len 2 | "a\0" | pad | len 2 | "b\0"
    let be = [0, 0, 0, 0, 0, 0, 0, 2, b'a', 0, 0, 0, 0, 0, 0, 2, b'b', 0];
    let m: PairDecision = from_cdr(&be).unwrap();
    assert_eq!((m.first.as_str(), m.second.as_str()), ("a", "b"));
}

#[test]
fn definition_lists_dependencies_like_rosbag2() {
    let own = include_str!("../../v2x_msgs/msg/VehicleStateArray.msg");
    let header = include_str!("../vendor/std_msgs/msg/Header.msg");
    let time = include_str!("../vendor/builtin_interfaces/msg/Time.msg");
    let state = include_str!("../../v2x_msgs/msg/VehicleState.msg");
    let bar = "=".repeat(80);
    let want = format!(
        "{own}\n{bar}\nMSG: std_msgs/Header\n{header}\n{bar}\nMSG: builtin_interfaces/Time\n{time}\
         \n{bar}\nMSG: v2x_msgs/VehicleState\n{state}"
    );
    assert_eq!(VehicleStateArray::DEFINITION, want);
    assert_eq!(VehicleState::DEFINITION, state);
}

#[test]
fn constants_come_from_the_msg_files() {
    assert_eq!(crate::msg::Route::TURN_LEFT, 2);
    assert_eq!(crate::msg::NegotiationRecord::LEVEL_INTER_GROUP, 1);
    assert_eq!(crate::rcl_interfaces::Log::WARN, 30);
}

#[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
struct Wide {
    #[serde(with = "crate::__private::fixed_array")]
    values: [u16; 40],
    tail: u8,
}

#[test]
fn fixed_arrays_of_any_length_have_no_length_prefix() {
    let wide = Wide {
        values: std::array::from_fn(|i| i as u16 * 3),
        tail: 9,
    };
    let mut bytes = Vec::new();
    to_writer_with_rep_id(&mut bytes, &wide, RepresentationIdentifier::CDR_LE).unwrap();
    assert_eq!(bytes.len(), 40 * 2 + 1);
    assert_eq!(&bytes[2..4], &3u16.to_le_bytes());
    let (back, used) =
        deserialize_from_cdr_with_rep_id::<Wide>(&bytes, RepresentationIdentifier::CDR_LE).unwrap();
    assert_eq!((back, used), (wide, bytes.len()));
}

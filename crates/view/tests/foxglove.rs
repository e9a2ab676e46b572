//! The Foxglove WebSocket protocol's messages as `view --foxglove` writes
//! and reads them (the live exchange is tested with the binary, in
//! crates/cli/tests/view.rs).
#![allow(clippy::unwrap_used)] // test code: an unwrap is the assertion

use labelfuse_view::foxglove::{Channel, ClientOp, advertise, message_frame, parse_client, server_info};
use labelfuse_view::live::SceneMessage;

#[test]
fn a_message_frame_is_opcode_subscription_time_payload() {
    let m = SceneMessage {
        channel: 3,
        log_ns: 0x0102_0304_0506_0708,
        json: b"{}".to_vec(),
    };
    assert_eq!(
        message_frame(7, &m),
        [1, 7, 0, 0, 0, 8, 7, 6, 5, 4, 3, 2, 1, b'{', b'}']
    );
}

#[test]
fn client_messages_are_read_or_refused_with_the_reason() {
    assert_eq!(
        parse_client(r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":1},{"id":5,"channelId":2}]}"#),
        Ok(ClientOp::Subscribe(vec![(0, 1), (5, 2)]))
    );
    assert_eq!(
        parse_client(r#"{"op":"unsubscribe","subscriptionIds":[5]}"#),
        Ok(ClientOp::Unsubscribe(vec![5]))
    );
    assert_eq!(parse_client(r#"{"op":"advertise","channels":[]}"#), Ok(ClientOp::Other));
    let e = parse_client(r#"{"op":"subscribe","subscriptions":[{"id":-1,"channelId":1}]}"#).unwrap_err();
    assert!(e.contains("`id`"), "{e}");
    assert!(parse_client("not json").unwrap_err().contains("not JSON"));
    assert!(
        parse_client(r#"{"op":"subscribe"}"#)
            .unwrap_err()
            .contains("subscriptions")
    );
}

#[test]
fn the_server_announces_itself_and_each_scene_channel_with_its_schema() {
    let info: serde_json::Value = serde_json::from_str(&server_info("net")).unwrap();
    assert_eq!(info["op"], "serverInfo");
    assert!(
        info["capabilities"].as_array().unwrap().is_empty(),
        "read-only: no client publishing"
    );
    let channels = [Channel {
        id: 1,
        topic: "/labelfuse/net/fusion/c/consensus/scene".into(),
    }];
    let adv: serde_json::Value = serde_json::from_str(&advertise(&channels)).unwrap();
    let c = &adv["channels"][0];
    assert_eq!((c["id"].as_u64(), c["encoding"].as_str()), (Some(1), Some("json")));
    let schema: serde_json::Value = serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
    assert_eq!(schema["title"], c["schemaName"]);
    assert_eq!(c["schemaEncoding"], "jsonschema");
}

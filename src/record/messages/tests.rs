//! The log messages' encodings: round trips and the schemas they name.

use super::*;
use serde_json::Value;

pub(crate) fn sample(topic: Topic) -> LogMessage {
    let t = Time::from_ns(1_700_000_000_123_456_789);
    match topic {
        Topic::Plan => PlanMsg {
            timestamp: t,
            plan_id: "p1".into(),
            machine: "PRRR+2RRR".into(),
            unlocked: vec![1],
            scheme: "prepositioning".into(),
            objective: "tau/tau_max + kappa/kappa_max".into(),
            decision_variables: vec![0.01],
            cost: 1.203,
            cost_terms: vec![CostTerm {
                name: "torque".into(),
                value: 0.44,
                weight: 1.0,
            }],
            joint_names: vec!["theta1".into(), "delta1".into()],
            t_s: vec![0.0, 1.0],
            theta_rad: vec![vec![0.1, 0.2]],
            delta_m: vec![vec![0.0, 0.01]],
            tau_nm: vec![vec![0.1, -0.176], vec![1.0, 2.0]],
            kappa: vec![2.0, 2.286],
        }
        .into(),
        Topic::Setpoints => SetpointsMsg {
            timestamp: t,
            plan_id: "p1".into(),
            t_s: 0.5,
            t_plan_s: 0.25,
            name: vec!["theta1".into()],
            position: vec![0.1],
            velocity: vec![0.2],
            acceleration: vec![-0.3],
        }
        .into(),
        Topic::PlanTrajectory => PlanSampleMsg {
            timestamp: t,
            plan_id: "p1".into(),
            t_plan_s: 0.25,
            name: vec!["theta1".into(), "delta1".into()],
            position: vec![0.1, 0.01],
            effort_name: vec!["theta1".into()],
            effort: vec![0.12],
            kappa: 2.1,
        }
        .into(),
        Topic::JointState => JointStateMsg {
            timestamp: t,
            t_s: 0.0,
            name: vec!["theta1".into()],
            position: vec![0.1],
            velocity: vec![0.2],
            effort: vec![0.3],
            current: vec![0.4],
        }
        .into(),
        Topic::CanFrames => CanFrameMsg::new(
            1,
            0x181,
            2,
            &[0xde, 0xad],
            CanFrameKind::Data,
            Direction::Rx,
        )
        .into(),
        Topic::ConsoleState => StateTransitionMsg {
            timestamp: t,
            from: "idle".into(),
            to: "planning".into(),
            reason: "optimise".into(),
        }
        .into(),
        Topic::ConsoleLog => LogMsg::new(1, LogLevel::Info, "console", "hello").into(),
        Topic::Faults => FaultMsg {
            error_register: Some(0x21),
            drive: 2,
            axis: "theta2".into(),
            ..FaultMsg::plain(t.as_ns(), "node 2", 0x8611, "following error")
        }
        .into(),
        Topic::OptimiserProgress => OptimiserProgressMsg {
            timestamp: t,
            phase: "global".into(),
            iteration: 3,
            evaluations: 120,
            best_cost: 1.2,
            best_terms: vec![],
            best_x: vec![0.1, 0.2],
            elapsed_s: 0.3,
        }
        .into(),
        Topic::Execution => ExecutionMsg {
            timestamp: t,
            plan_id: "p1".into(),
            event: ExecutionEvent::Start,
            start: t,
            end: t,
            outcome: String::new(),
        }
        .into(),
        Topic::Scene => SceneUpdate {
            deletions: vec![],
            entities: vec![foxglove::messages::SceneEntity {
                id: "arms".into(),
                frame_id: "base".into(),
                ..Default::default()
            }],
        }
        .into(),
    }
}

/// Every key of `value` is a property of `schema`, recursively through objects and arrays.
fn keys_in_schema(value: &Value, schema: &Value, path: &str) {
    match value {
        Value::Object(map) => {
            let props = schema["properties"]
                .as_object()
                .unwrap_or_else(|| panic!("{path}: schema has no properties"));
            for (k, v) in map {
                let sub = props
                    .get(k)
                    .unwrap_or_else(|| panic!("{path}.{k}: not in the schema"));
                keys_in_schema(v, sub, &format!("{path}.{k}"));
            }
            if let Some(req) = schema["required"].as_array() {
                for r in req {
                    let r = r.as_str().unwrap();
                    assert!(map.contains_key(r), "{path}.{r}: required but not written");
                }
            }
        }
        Value::Array(items) => {
            for v in items {
                keys_in_schema(v, &schema["items"], &format!("{path}[]"));
            }
        }
        _ => {}
    }
}

#[test]
fn every_schema_is_json_titled_with_its_schema_name_and_matches_its_struct() {
    for topic in Topic::ALL {
        let msg = sample(topic);
        let back = LogMessage::decode(topic, &msg.encode().unwrap()).unwrap();
        assert_eq!(back, msg, "{}", topic.name());
        if topic.is_foxglove() {
            // Described by the SDK's descriptor set, named as its type.
            assert!(topic.schema_data().len() > 100);
            assert!(topic.schema_name().starts_with("foxglove."));
            continue;
        }
        let schema: Value = serde_json::from_str(topic.schema())
            .unwrap_or_else(|e| panic!("{}: {e}", topic.name()));
        assert_eq!(schema["title"], topic.schema_name());
        let msg = sample(topic);
        assert_eq!(msg.topic(), topic);
        let json: Value = serde_json::from_slice(&msg.to_json().unwrap()).unwrap();
        keys_in_schema(&json, &schema, topic.name());
        let back = LogMessage::decode(topic, &msg.to_json().unwrap()).unwrap();
        assert_eq!(back, msg);
    }
}

#[test]
fn foxglove_log_schema_has_exactly_the_foxglove_fields() {
    let schema: Value = serde_json::from_str(LOG_SCHEMA).unwrap();
    let mut keys: Vec<_> = schema["properties"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    keys.sort();
    assert_eq!(
        keys,
        ["file", "level", "line", "message", "name", "timestamp"]
    );
    assert_eq!(Topic::ConsoleLog.schema_name(), "foxglove.Log");
}

#[test]
fn non_finite_cost_is_written_as_null_and_reads_back_as_nan() {
    let LogMessage::Plan(mut plan) = sample(Topic::Plan) else {
        unreachable!()
    };
    plan.cost = f64::INFINITY;
    let json = LogMessage::Plan(plan).to_json().unwrap();
    let LogMessage::Plan(back) = LogMessage::decode(Topic::Plan, &json).unwrap() else {
        unreachable!()
    };
    assert!(back.cost.is_nan());
}

#[test]
fn time_splits_nanoseconds() {
    let t = Time::from_ns(1_700_000_000_123_456_789);
    assert_eq!((t.sec, t.nsec), (1_700_000_000, 123_456_789));
    assert_eq!(t.as_ns(), 1_700_000_000_123_456_789);
}

#[test]
fn topic_names_round_trip() {
    for t in Topic::ALL {
        assert_eq!(Topic::from_name(t.name()), Some(t));
    }
    assert_eq!(Topic::from_name("/nope"), None);
}

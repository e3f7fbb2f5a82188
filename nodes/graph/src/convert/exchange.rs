//! `/v2x/negotiation/exchanges`: what an LLM was sent and what it answered.

use v2x_llm::{Exchange, Validation};
use v2x_msgs::builtin_interfaces::Time;
use v2x_msgs::msg;

use super::{header, invalid, MAP_FRAME};
use crate::error::InputResult;

/// The message of one LLM exchange made by `node` while negotiating `division_id` (the
/// frame of simulation time `stamp`).
pub fn exchange_msg(
    stamp: Time,
    node: &str,
    division_id: u32,
    e: &Exchange,
) -> msg::ReasonerExchange {
    let (validation, validation_detail) = match &e.validation {
        Validation::Valid => (msg::ReasonerExchange::VALIDATION_VALID, String::new()),
        Validation::Invalid { reason } => {
            (msg::ReasonerExchange::VALIDATION_INVALID, reason.clone())
        }
        Validation::Failed { error } => (msg::ReasonerExchange::VALIDATION_FAILED, error.clone()),
    };
    msg::ReasonerExchange {
        header: header(stamp, MAP_FRAME),
        node: node.to_string(),
        division_id,
        seq: e.seq,
        decision: e.decision.as_str().to_string(),
        subject: e.subject.clone(),
        round: e.round,
        template_id: e.template.clone(),
        model: e.model.clone(),
        system_prompt: e.system.clone(),
        user_prompt: e.prompt.clone(),
        reply_schema: e.schema.to_string(),
        has_reply: e.reply.is_some(),
        reply: e.reply.clone().unwrap_or_default(),
        latency_s: e.latency_s,
        prompt_tokens: e.prompt_tokens,
        completion_tokens: e.completion_tokens,
        validation,
        validation_detail,
    }
}

/// The messages of `exchanges`, made by `node` while negotiating `division_id` from the
/// frame of `stamp`.
pub fn exchange_msgs<'a>(
    exchanges: Vec<Exchange>,
    node: &'a str,
    stamp: &'a Time,
    division_id: u32,
) -> impl Iterator<Item = msg::ReasonerExchange> + 'a {
    exchanges
        .into_iter()
        .map(move |e| exchange_msg(stamp.clone(), node, division_id, &e))
}

/// The exchange a [`exchange_msg`] carries, checked (decision, schema, validation).
pub fn exchange_from_msg(m: &msg::ReasonerExchange) -> InputResult<Exchange> {
    let decision = serde_json::from_value(serde_json::Value::String(m.decision.clone()))
        .map_err(|_| invalid(format!("unknown decision {:?}", m.decision)))?;
    let schema = serde_json::from_str(&m.reply_schema)
        .map_err(|e| invalid(format!("reply schema is not JSON: {e}")))?;
    let validation = match m.validation {
        msg::ReasonerExchange::VALIDATION_VALID => Validation::Valid,
        msg::ReasonerExchange::VALIDATION_INVALID => Validation::Invalid {
            reason: m.validation_detail.clone(),
        },
        msg::ReasonerExchange::VALIDATION_FAILED => Validation::Failed {
            error: m.validation_detail.clone(),
        },
        v => return Err(invalid(format!("unknown validation {v}"))),
    };
    if !m.latency_s.is_finite() || m.latency_s < 0.0 {
        return Err(invalid(format!("latency {} s", m.latency_s)));
    }
    Ok(Exchange {
        seq: m.seq,
        decision,
        subject: m.subject.clone(),
        round: m.round,
        template: m.template_id.clone(),
        model: m.model.clone(),
        system: m.system_prompt.clone(),
        prompt: m.user_prompt.clone(),
        schema,
        reply: m.has_reply.then(|| m.reply.clone()),
        latency_s: m.latency_s,
        prompt_tokens: m.prompt_tokens,
        completion_tokens: m.completion_tokens,
        validation,
    })
}

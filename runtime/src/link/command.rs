//! The command sender: one COMMAND_LONG (#76) at a time, sent until the
//! vehicle accepts it.
//!
//! The firmware has one command in flight at a time (set the mode, arm,
//! take off, ask for the home position). One that goes unanswered for
//! `retry_ms` is sent again with its `confirmation` counted up (the command
//! protocol's way to tell a retransmission from a new command); one the
//! vehicle refuses (a COMMAND_ACK, #77, with any result but ACCEPTED) stays
//! pending and is sent again the same way, so a vehicle that is busy for a
//! moment is asked again. The sender never gives up on its own: each
//! command belongs to a set-up phase, and the phase's `setup_timeout_ms`
//! is the firmware's. What an accepted command leads to is the firmware's
//! too: the sender reports [`CommandEvent`]s.

use mavlink::dialects::common::{MavCmd, MavResult, COMMAND_LONG_DATA};

use crate::link::firmware::{FirmwareCounters, Outbox, Port};
use crate::link::wire;

/// What an answer to the pending command tells the firmware.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum CommandEvent {
    /// The vehicle accepted this command; nothing is pending any more.
    Acked(MavCmd),
    /// The vehicle refused this command; it stays pending, to be sent again.
    Refused(MavCmd),
}

/// The command in flight.
#[derive(Clone, Copy, Debug)]
struct PendingCommand {
    command: MavCmd,
    params: [f32; 7],
    /// When it last went out: `retry_ms` counts from here.
    sent_ms: u64,
    /// COMMAND_LONG.confirmation of that sending: 0, then one more for
    /// every retransmission.
    confirmation: u8,
}

/// At most one command in flight, and its retry.
#[derive(Clone, Debug)]
pub(crate) struct CommandSender {
    pending: Option<PendingCommand>,
}

impl CommandSender {
    /// A sender with nothing in flight.
    pub(crate) fn new() -> CommandSender {
        CommandSender { pending: None }
    }

    /// Whether no command is in flight.
    pub(crate) fn idle(&self) -> bool {
        self.pending.is_none()
    }

    /// Forgets the command in flight: its phase is over.
    pub(crate) fn cancel(&mut self) {
        self.pending = None;
    }

    /// Sends `command` with `params` (COMMAND_LONG's param1 to param7),
    /// replacing any command in flight.
    pub(crate) fn send(
        &mut self,
        now_ms: u64,
        command: MavCmd,
        params: [f32; 7],
        port: &mut Port,
        out: &mut Outbox,
    ) {
        self.transmit(now_ms, command, params, 0, port, out);
    }

    /// Lets time pass: the command in flight goes out again once `retry_ms`
    /// passed without it being accepted.
    pub(crate) fn poll(&mut self, now_ms: u64, retry_ms: u64, port: &mut Port, out: &mut Outbox) {
        if let Some(c) = self.pending {
            if now_ms.saturating_sub(c.sent_ms) >= retry_ms {
                port.counters.retries += 1;
                let confirmation = c.confirmation.saturating_add(1);
                self.transmit(now_ms, c.command, c.params, confirmation, port, out);
            }
        }
    }

    /// A COMMAND_ACK from the autopilot: an answer to the command in
    /// flight, or (with none, or for another command) counted as ignored.
    pub(crate) fn on_ack(
        &mut self,
        command: MavCmd,
        result: MavResult,
        counters: &mut FirmwareCounters,
    ) -> Option<CommandEvent> {
        let Some(pending) = self.pending else {
            counters.rx.ignored += 1;
            return None;
        };
        if pending.command != command {
            counters.rx.ignored += 1;
            return None;
        }
        if result != MavResult::MAV_RESULT_ACCEPTED {
            // Keep it pending: `poll` asks again after `retry_ms`, until the
            // set-up timeout.
            counters.commands_refused += 1;
            return Some(CommandEvent::Refused(command));
        }
        self.pending = None;
        Some(CommandEvent::Acked(command))
    }

    fn transmit(
        &mut self,
        now_ms: u64,
        command: MavCmd,
        params: [f32; 7],
        confirmation: u8,
        port: &mut Port,
        out: &mut Outbox,
    ) {
        self.pending = Some(PendingCommand {
            command,
            params,
            sent_ms: now_ms,
            confirmation,
        });
        let cmd = COMMAND_LONG_DATA {
            param1: params[0],
            param2: params[1],
            param3: params[2],
            param4: params[3],
            param5: params[4],
            param6: params[5],
            param7: params[6],
            command,
            target_system: wire::VEHICLE_SYSTEM,
            target_component: wire::AUTOPILOT_COMPONENT,
            confirmation,
        };
        port.send(&cmd, out);
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use mavlink::dialects::common::{MavAutopilot, MavCmd, MavMessage, MavResult};

    use super::{CommandEvent, CommandSender};
    use crate::link::firmware::harness::{port, setpoints, Harness};
    use crate::link::firmware::{FirmwareConfig, Outbox, Phase, SetupFailure, SetupStep};

    /// The sender on its own: a retry counts `confirmation` up, a refusal
    /// keeps the command pending, an ack for another command is ignored,
    /// and the acceptance ends it.
    #[test]
    fn a_command_is_sent_again_with_its_confirmation_until_accepted() {
        let (mut port, mut out) = (port(), Outbox::new());
        let mut sender = CommandSender::new();
        let arm = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
        sender.send(
            0,
            arm,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            &mut port,
            &mut out,
        );
        sender.poll(199, 200, &mut port, &mut out);
        sender.poll(200, 200, &mut port, &mut out);
        let confirmations: Vec<u8> = Harness::answers(&out)
            .iter()
            .filter_map(|m| match m {
                MavMessage::COMMAND_LONG(c) if c.command == arm => Some(c.confirmation),
                _ => None,
            })
            .collect();
        assert_eq!(confirmations, [0, 1]);
        assert_eq!(port.counters.retries, 1);
        let busy = MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
        let accepted = MavResult::MAV_RESULT_ACCEPTED;
        let c = &mut port.counters;
        assert_eq!(
            sender.on_ack(arm, busy, c),
            Some(CommandEvent::Refused(arm))
        );
        assert!(!sender.idle());
        assert_eq!(
            sender.on_ack(MavCmd::MAV_CMD_NAV_TAKEOFF, accepted, c),
            None
        );
        assert_eq!(c.rx.ignored, 1);
        assert_eq!(
            sender.on_ack(arm, accepted, c),
            Some(CommandEvent::Acked(arm))
        );
        assert!(sender.idle());
        assert_eq!(sender.on_ack(arm, accepted, c), None, "nothing pending");
        assert_eq!((c.commands_refused, c.rx.ignored), (1, 2));
    }

    #[test]
    fn a_set_up_step_that_never_ends_times_out() {
        let cfg = FirmwareConfig::default();
        let mut b = Harness::new(cfg);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        b.poll(cfg.params_timeout_ms);
        b.fence_count(0);
        assert_eq!(b.fw.phase(), Phase::Arm);
        for _ in 0..(cfg.setup_timeout_ms / cfg.retry_ms) {
            b.poll(cfg.retry_ms);
        }
        assert_eq!(
            b.fw.phase(),
            Phase::Failed(SetupFailure::Timeout {
                step: SetupStep::Arm
            })
        );
    }

    /// A refused offboard request settles the doubt: streaming goes on.
    #[test]
    fn a_refused_offboard_request_streams_on() {
        let mut b = Harness::px4_streaming(FirmwareConfig::default());
        let mut t = 1000;
        for _ in 0..50 {
            let sent = b.position(t, [50.0, 50.0, 20.0]);
            t += 100;
            if sent
                .iter()
                .any(|m| matches!(m, MavMessage::COMMAND_LONG(_)))
            {
                break;
            }
        }
        assert_eq!(b.fw.phase(), Phase::Stream);
        b.send(&mavlink::dialects::common::COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_DO_SET_MODE,
            result: MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            ..Default::default()
        });
        let sent = b.position(t, [50.0, 50.0, 20.0]);
        assert_eq!(setpoints(&sent).len(), 1, "{sent:?}");
        assert_eq!(b.fw.counters().ticks_awaiting_mode, 0);
    }
}

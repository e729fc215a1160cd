//! The test's state machine: the states every daemon reports, and the transitions the loop may take.

/// The state of a test, as every daemon reports it.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    strum::IntoStaticStr,
)]
#[serde(rename_all = "kebab-case")]
#[strum(serialize_all = "kebab-case")]
#[repr(u32)]
pub enum TestState {
    /// Started, config loaded.
    #[default]
    Idle = 0,
    /// Rig armed, at rest.
    Armed = 1,
    /// The ring warms up; the rig holds.
    RampIn = 2,
    /// Ticking.
    Running = 3,
    /// Ramping to a hold after a clean end or a stop request.
    RampOut = 4,
    /// Ramping to a safe hold after a latched fault.
    Abort = 5,
    /// Ended cleanly.
    Done = 6,
    /// Ended on a latched fault.
    Latched = 7,
}

impl TestState {
    /// Decodes a state code (unknown codes read as Latched: the safe assumption).
    pub fn from_code(c: u32) -> Self {
        match c {
            0 => TestState::Idle,
            1 => TestState::Armed,
            2 => TestState::RampIn,
            3 => TestState::Running,
            4 => TestState::RampOut,
            5 => TestState::Abort,
            6 => TestState::Done,
            _ => TestState::Latched,
        }
    }

    /// The name in telemetry and summaries.
    pub fn name(self) -> &'static str {
        self.into()
    }
}

/// What moves a test from one [`TestState`] to the next.
#[derive(Debug, Clone, Copy, PartialEq, Eq, strum::EnumIter)]
pub enum SafetyEvent {
    /// The rig is armed and at rest (a stage without a rig: its ports are open, its stage built).
    Arm,
    /// The start barrier begins: probes go round the ring.
    StartBarrier,
    /// Tick 0: commands reach the rig.
    FirstTick,
    /// The test stops cleanly: after its last tick, or on a stop request.
    Stop,
    /// A latched fault: a trip, a peer's failure, an overrun abort, a failed write.
    Fault,
    /// The ramp to the hold is done (at once for a stage that holds no rig).
    Held,
}

/// A transition the state machine does not have.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("safety state machine: no transition from {} on {event:?}", from.name())]
pub struct IllegalTransition {
    /// The state the test was in.
    pub from: TestState,
    /// The event refused.
    pub event: SafetyEvent,
}

impl TestState {
    /// The state `event` leads to from this one, or the refusal: the diagram of
    /// [`crate::safety`], and nothing else.
    pub fn next(self, event: SafetyEvent) -> Result<TestState, IllegalTransition> {
        use SafetyEvent as E;
        use TestState as S;
        let to = match (self, event) {
            (S::Idle, E::Arm) => S::Armed,
            (S::Armed, E::StartBarrier) => S::RampIn,
            (S::RampIn, E::FirstTick) => S::Running,
            // Nothing armed yet: nothing to ramp.
            (S::Idle, E::Stop) => S::Done,
            (S::Idle, E::Fault) => S::Latched,
            // Armed, at the barrier or running: the command ramps to a hold first.
            (S::Armed | S::RampIn | S::Running, E::Stop) => S::RampOut,
            (S::Armed | S::RampIn | S::Running | S::RampOut, E::Fault) => S::Abort,
            (S::RampOut, E::Held) => S::Done,
            (S::Abort, E::Held) => S::Latched,
            (from, event) => return Err(IllegalTransition { from, event }),
        };
        Ok(to)
    }

    /// Whether the test has ended (Done or Latched): no transition leaves it.
    pub fn is_final(self) -> bool {
        matches!(self, TestState::Done | TestState::Latched)
    }
}

/// The state a daemon's loop is in, changed only through [`TestState::next`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StateMachine {
    state: TestState,
}

impl StateMachine {
    /// A test that has just started (Idle).
    pub fn new() -> Self {
        StateMachine::default()
    }

    /// The current state.
    #[inline]
    pub fn state(&self) -> TestState {
        self.state
    }

    /// Takes `event`, or refuses it and stays where it is.
    #[inline]
    pub fn go(&mut self, event: SafetyEvent) -> Result<TestState, IllegalTransition> {
        self.state = self.state.next(event)?;
        Ok(self.state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use strum::IntoEnumIterator;

    /// Ends a test from wherever it is, as the loop does: the stop or the fault (unless it is
    /// ramping already), then the hold; an ended test stays as it is.
    fn end(m: &mut StateMachine, fault: bool) -> Result<TestState, IllegalTransition> {
        if m.state().is_final() {
            return Ok(m.state());
        }
        let ramping = match m.state() {
            TestState::Abort => true,
            TestState::RampOut => !fault,
            _ => false,
        };
        if !ramping {
            m.go(if fault {
                SafetyEvent::Fault
            } else {
                SafetyEvent::Stop
            })?;
        }
        // From Idle a stop or a fault ends the test at once: nothing was armed to ramp.
        if m.state().is_final() {
            return Ok(m.state());
        }
        m.go(SafetyEvent::Held)
    }

    const ALL: [TestState; 8] = [
        TestState::Idle,
        TestState::Armed,
        TestState::RampIn,
        TestState::Running,
        TestState::RampOut,
        TestState::Abort,
        TestState::Done,
        TestState::Latched,
    ];

    #[test]
    fn a_clean_test_walks_the_diagram_from_idle_to_done() {
        let mut m = StateMachine::new();
        let path: Vec<_> = [
            SafetyEvent::Arm,
            SafetyEvent::StartBarrier,
            SafetyEvent::FirstTick,
            SafetyEvent::Stop,
            SafetyEvent::Held,
        ]
        .into_iter()
        .map(|e| m.go(e).unwrap())
        .collect();
        use TestState as S;
        assert_eq!(path, [S::Armed, S::RampIn, S::Running, S::RampOut, S::Done]);
    }

    #[test]
    fn a_fault_anywhere_before_the_end_latches_and_an_ended_test_takes_nothing() {
        for from in ALL {
            let mut m = StateMachine { state: from };
            let ended = end(&mut m, true).unwrap();
            let want = if from == TestState::Done {
                TestState::Done
            } else {
                TestState::Latched
            };
            assert_eq!(ended, want, "from {from:?}");
            for e in SafetyEvent::iter() {
                assert!(ended.next(e).is_err(), "{ended:?} took {e:?}");
            }
        }
    }

    #[test]
    fn only_the_diagrams_transitions_are_taken() {
        use SafetyEvent as E;
        use TestState as S;
        let allowed = [
            (S::Idle, E::Arm),
            (S::Armed, E::StartBarrier),
            (S::RampIn, E::FirstTick),
            (S::Idle, E::Stop),
            (S::Idle, E::Fault),
            (S::Armed, E::Stop),
            (S::RampIn, E::Stop),
            (S::Running, E::Stop),
            (S::Armed, E::Fault),
            (S::RampIn, E::Fault),
            (S::Running, E::Fault),
            (S::RampOut, E::Fault),
            (S::RampOut, E::Held),
            (S::Abort, E::Held),
        ];
        for from in ALL {
            for e in SafetyEvent::iter() {
                let got = from.next(e);
                assert_eq!(
                    got.is_ok(),
                    allowed.contains(&(from, e)),
                    "{from:?} on {e:?}"
                );
                if let Err(refused) = got {
                    assert_eq!((refused.from, refused.event), (from, e));
                    assert!(refused.to_string().contains(from.name()), "{refused}");
                }
            }
        }
        // Nothing is ever running without having been armed and through the barrier.
        assert!(S::Idle.next(E::FirstTick).is_err());
        assert!(S::Armed.next(E::FirstTick).is_err());
    }

    #[test]
    fn a_clean_stop_ends_done_from_every_state_that_is_not_faulted() {
        use TestState as S;
        for (from, want) in [
            (S::Idle, S::Done),
            (S::Armed, S::Done),
            (S::RampIn, S::Done),
            (S::Running, S::Done),
            (S::RampOut, S::Done),
            (S::Abort, S::Latched),
            (S::Latched, S::Latched),
        ] {
            let mut m = StateMachine { state: from };
            assert_eq!(end(&mut m, false).unwrap(), want, "from {from:?}");
        }
    }
    #[test]
    fn states_round_trip_through_their_codes() {
        for s in [
            TestState::Idle,
            TestState::Armed,
            TestState::RampIn,
            TestState::Running,
            TestState::RampOut,
            TestState::Abort,
            TestState::Done,
            TestState::Latched,
        ] {
            assert_eq!(TestState::from_code(s as u32), s);
        }
        assert_eq!(TestState::from_code(99), TestState::Latched);
    }
}

//! The platform jog as the session runs it: a task stepping the platform through the inverse
//! kinematics (`plan::jog`) while the jog is held, each step a short rest-to-rest move of the
//! rig, so the platform moves at the commanded rate whatever the command repeat rate.

use super::{Event, JogError, PlatformDof, PlatformJogError};
use crate::model::Manipulator;
use crate::plan::jog::{PLATFORM_STEP_S, platform_step};
use crate::profile::Profile;
use crate::rig::Rig;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::mpsc;

/// A platform jog shared between the session and its stepping task.
struct Shared {
    /// The stepping task runs.
    busy: AtomicBool,
    /// The jog is held: the task takes another step after this one.
    active: AtomicBool,
    /// The latest jog command: the degree of freedom and its velocity.
    command: Mutex<(PlatformDof, f64)>,
    /// The pose of the last step: forward kinematics starts from it.
    pose: Mutex<Option<[f64; 3]>>,
}

/// A mutex's value; a panic elsewhere leaves nothing half-done in these plain values.
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

#[derive(Clone)]
pub(super) struct PlatformJog(Arc<Shared>);

impl Default for PlatformJog {
    fn default() -> PlatformJog {
        PlatformJog(Arc::new(Shared {
            busy: AtomicBool::new(false),
            active: AtomicBool::new(false),
            command: Mutex::new((PlatformDof::X, 0.0)),
            pose: Mutex::new(None),
        }))
    }
}

impl PlatformJog {
    /// Jog (or go on jogging) along `dof` at `velocity` from the measured joints `position`;
    /// a failure ends the jog with `Event::JogEnded(Err)`.
    pub fn command(
        &self,
        dof: PlatformDof,
        velocity: f64,
        rig: Option<Rig>,
        profile: &Profile,
        position: [f64; 6],
        ev: mpsc::UnboundedSender<Event>,
    ) {
        let s = &self.0;
        *lock(&s.command) = (dof, velocity);
        s.active.store(true, Ordering::SeqCst);
        if s.busy.swap(true, Ordering::SeqCst) {
            return; // the stepping task runs and takes the latest command at its next step
        }
        let Some(rig) = rig else {
            s.busy.store(false, Ordering::SeqCst);
            return;
        };
        let m = Manipulator::new(profile, rig.config().unlocked);
        let s = self.0.clone();
        // Step after step while the jog is held (the dead-man or a stop clears `active`).
        tokio::spawn(async move {
            let mut position = position;
            let result = loop {
                let (dof, velocity) = *lock(&s.command);
                let guess = *lock(&s.pose);
                let step = match platform_step(&m, position, guess, dof, velocity) {
                    Ok(step) => step,
                    Err(e) => break Err(PlatformJogError::Step(e)),
                };
                *lock(&s.pose) = Some(step.pose);
                if let Err(e) = rig.move_to(step.target, PLATFORM_STEP_S).await {
                    break Err(PlatformJogError::Rig(e));
                }
                position = step.target;
                if !s.active.load(Ordering::SeqCst) {
                    break Ok(());
                }
            };
            s.busy.store(false, Ordering::SeqCst);
            if let Err(e) = result {
                let _ = ev.send(Event::JogEnded(Err(JogError::Platform(e))));
            }
        });
    }

    /// Take no further step (an e-stop: the rig stops the one under way itself).
    pub fn release(&self) {
        self.0.active.store(false, Ordering::SeqCst);
    }

    /// End the jog: the last step ends by itself, then `Event::JogEnded(Ok)`.
    pub fn end(&self, ev: mpsc::UnboundedSender<Event>) {
        self.release();
        let s = self.0.clone();
        tokio::spawn(async move {
            while s.busy.load(Ordering::SeqCst) {
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
            let _ = ev.send(Event::JogEnded(Ok(())));
        });
    }
}

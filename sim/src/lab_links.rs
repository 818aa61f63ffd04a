//! Real robots at the binary's edge: Ctrl-C for every run, and the ROS 2 links of a scenario's
//! real robots (with the `ros2` feature; without it, a run on real robots says how to get it).

use crate::twin::Twin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// A run that ended on Ctrl-C (the process exits with 130, as shells expect).
#[derive(Debug, thiserror::Error)]
#[error("interrupted (Ctrl-C): every robot stopped and every board switched off; what ran so far was written")]
pub struct Interrupted;

static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();

/// The process's Ctrl-C flag: the first Ctrl-C asks every run to end cleanly after its step,
/// a second one exits at once.
pub fn interrupt_flag() -> Arc<AtomicBool> {
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        let installed = ctrlc::set_handler(move || {
            if f.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
            eprintln!(
                "\nstopping: every robot to zero, every board off (Ctrl-C again quits at once)"
            );
        });
        if let Err(e) = installed {
            eprintln!("warning: Ctrl-C will not stop runs cleanly: {e}");
        }
        flag
    })
    .clone()
}

/// The twin as the command line runs it: real robots are reached over ROS 2 where this build
/// has it, and a single run (`interruptible`) ends cleanly on Ctrl-C. Trials keep the default
/// Ctrl-C, which ends the process: their finished trials are on disk already, and an
/// interrupted one must not count as a failure.
pub fn prepare(twin: Twin<'_>, interruptible: bool) -> Twin<'_> {
    let twin = if interruptible {
        twin.with_interrupt(interrupt_flag())
    } else {
        twin
    };
    #[cfg(feature = "ros2")]
    let twin = twin.with_lab(Arc::new(ros2::Ros2Connector));
    twin
}

/// Whether Ctrl-C was pressed (false where the handler was never installed).
pub fn interrupted() -> bool {
    FLAG.get().is_some_and(|f| f.load(Ordering::SeqCst))
}

#[cfg(feature = "ros2")]
pub mod ros2 {
    use robots::RobotLink;
    use runtime::lab_connector::{Connected, LabConnector};
    use scenario::lab::PoseSpec;
    use scenario::Scenario;

    /// Opens one ROS 2 node and each robot's topics.
    pub struct Ros2Connector;

    impl LabConnector for Ros2Connector {
        fn connect(&self, sc: &Scenario) -> Result<Connected, String> {
            let mut session =
                ros2_backend::Session::open(&sc.lab.ros2).map_err(|e| e.to_string())?;
            let links = sc
                .robots
                .iter()
                .map(|r| {
                    let poses = r.link.poses == PoseSpec::Topic;
                    session
                        .link(&r.link.namespace, poses)
                        .map(|l| Box::new(l) as Box<dyn RobotLink>)
                        .map_err(|e| format!("robot `{}`: {e}", r.id))
                })
                .collect::<Result<Vec<_>, String>>()?;
            Ok(Connected {
                links,
                domain: session.domain(),
                keep: Box::new(session),
            })
        }
    }
}

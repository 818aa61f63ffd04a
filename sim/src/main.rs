//! `acoustobots`: the AcoustoBots digital twin on the command line.

use clap::{CommandFactory, Parser, Subcommand};
use sim::cli;

#[derive(Parser)]
#[command(
    name = "acoustobots",
    version,
    about = "Physics-based digital twin of AcoustoBots: TurtleBot3 robots levitating a bead over a floor map of the UK",
    long_about = "Physics-based digital twin of AcoustoBots: TurtleBot3 robots carrying an 8×8 array of \
40 kHz transducers that levitate a bead while they drive over a 4 m × 3 m floor map of the UK.\n\n\
Start with:\n  acoustobots run scenarios/london-liverpool-edinburgh.toml\n\n\
Scenario files are TOML: docs/scenarios.md gives every key, `acoustobots show FILE` prints a scenario with\nevery default filled in, and `--set KEY=VALUE` changes one key from the command line."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario headless at full speed and print a summary per robot
    #[command(
        long_about = "Run a scenario headless at full speed. Prints, per robot, the waypoints reached and \
when, success, distance driven and collisions, and the run's real-time factor.\n\n\
Examples:\n  acoustobots run scenarios/london-liverpool-edinburgh.toml\n  \
acoustobots run scenarios/crossing-routes.toml --out out/crossing\n  \
acoustobots run scenarios/london-liverpool-edinburgh.toml --trials 20 --json\n  \
acoustobots run scenarios/london-liverpool-edinburgh.toml --set levitation.enabled=false --set robots.0.profile=waffle_pi"
    )]
    Run(cli::run_cmd::RunArgs),
    /// Print the scenario a run would use, every default filled in (it runs to the same result)
    #[command(
        long_about = "Print the scenario a run would use, as a scenario file with every default filled in: \
each robot's whole profile, the bead's figures, the supervisor's settings. It runs to the same result as \
the file it came from (saved beside it, so that relative paths still resolve).\n\n\
Examples:\n  acoustobots show scenarios/london-liverpool-edinburgh.toml\n  \
acoustobots show scenarios/london-liverpool-edinburgh.toml --set robots.0.profile=waffle_pi --set levitation.enabled=false"
    )]
    Show(cli::show_cmd::ShowArgs),
    /// Check a real scenario's links without driving: topics and types, poses and odometry
    /// arriving, tracker bodies seen, boards reachable
    #[command(
        long_about = "Check the links of a scenario's real robots without driving them: that something \
subscribes to each robot's cmd_vel with the type the scenario sends (a mismatched Twist/TwistStamped is \
dropped without a word), that poses and odometry arrive and are fresh enough for the watchdog, that the \
PhaseSpace bridge sends the robots' rigid bodies with good confidence, that each robot stands at its \
start (its odometry is anchored there), and that each board's address does not refuse frames (an off frame is sent). Says what is wrong and what to change; exits 2 if \
anything is.\n\n\
Examples:\n  acoustobots check scenarios/lab/london-liverpool-edinburgh-ros2.toml\n  \
ROS_DOMAIN_ID=30 acoustobots check scenarios/lab/london-liverpool-edinburgh-ros2.toml --wait 5"
    )]
    Check(cli::check_cmd::CheckArgs),
    /// Pressure, Gor'kov potential and radiation force at points, for a board, a trap and a bead
    Field(cli::acoustics_cmds::FieldArgs),
    /// Trap planner: focus, equilibrium, stiffness and holding accelerations for a height (or 1–10 cm)
    Trap(cli::acoustics_cmds::TrapArgs),
    /// GS-PAT for given points and amplitudes: phases, amplitudes, |p| achieved, board frame in hex
    Solve(cli::acoustics_cmds::SolveArgs),
    /// Print the floor map (land, sea, cities), optionally with planned routes and driven paths
    Map(cli::map_cmd::MapArgs),
    /// Stress sweep: a base scenario over axes of motion and levitation, cells in parallel; CSV,
    /// survival map, worst-cell trace and the safe envelope
    #[command(
        long_about = "Stress sweep: a sweep file names a base scenario, the axes to sweep (scenario keys or \
parameters of a scripted manoeuvre) and seeds; each cell is a short simulation, run in parallel. \
Prints the worst cell and a one-line safe envelope; --out writes cells.csv, survival.png and worst.png.\n\n\
Example:\n  acoustobots stress scenarios/stress/turn-rate-height.toml --out out/stress/turn"
    )]
    Stress(cli::stress_cmd::StressArgs),
    /// Join the shards of a sweep, a set of trials or a training (run with --shard, or as Slurm
    /// or Kubernetes array jobs) into what one machine would have written
    #[command(
        long_about = "Join the shards of a batch into exactly what one machine would have written. `stress`, \
`run --trials` and `train` run with --shard I/N (or as a Slurm array task, or a pod of a Kubernetes \
Indexed Job with --shards N) each write a partial result into --out/shard-I-of-N; merge checks that the \
shards belong together (the same command, inputs and acoustobots version; every shard once) and writes, \
into the folder holding them (or --out): for a sweep cells.csv, survival.png, worst.png and the safe \
envelope; for trials the seed folders, trials.jsonl and trials.json; for a training the seed folders, \
curves.png and summary.json. A shard that did not finish has no shard.json: merge names it and how to \
run it again. The shards' files are left as they are (seed folders are hard-linked where they can be).\n\n\
Examples:\n  for i in 0 1 2 3; do acoustobots stress scenarios/stress/collision-speed.toml --shard $i/4 --out out/col -q; done\n  \
acoustobots merge out/col\n  \
acoustobots merge /scratch/a/out /scratch/b/out --out out/merged --input scenarios/stress/collision-speed.toml\n\n\
deploy/ has a Slurm batch script and a Kubernetes Indexed Job that do this (README, \"On a cluster\")."
    )]
    Merge(cli::merge_cmd::MergeArgs),
    /// The paper's evaluation (its Table 1): each scenario over fixed seeds; success rate,
    /// collisions, path length, time, coverage and budget; text, JSON and a PNG
    #[command(
        long_about = "The paper's evaluation (its Table 1) as a command: every scenario given (by default the \
four shipped ones) runs over seeds first-seed … first-seed + N − 1, in parallel, with its policy (the A* \
planner and path follower, or the learned MADDPG actor where the scenario's [policy] asks for it; the \
policy is a column). One row per \
scenario: success rate (and the seeds that failed), collisions per trial, the team's path length, the time \
until every robot finished, the longest any robot sat against an obstacle and, for coverage, the \
informative coverage (share of the achievable) and the budget used. --out writes evaluation.json and \
evaluation.png.\n\n\
Examples:\n  acoustobots evaluate\n  acoustobots evaluate scenarios/coverage-two-robots.toml --seeds 20 --out out/eval"
    )]
    Evaluate(cli::evaluate_cmd::EvaluateArgs),
    /// The grid world the learned policy trains in: `gridworld replay FILE --json`
    #[command(subcommand)]
    Gridworld(cli::policy_cmds::GridworldCmd),
    /// Train the MADDPG policy on the grid world over seeds: metrics, curves, checkpoints
    #[command(
        long_about = "Train the paper's MADDPG navigation policy on the grid world, seeds side by side (one libtorch thread each) with a progress bar. Writes, under --out, seed-<s>/metrics.csv (one row an episode), seed-<s>/actors.safetensors (the actors, for `eval` and for robots), seed-<s>/checkpoint.* (every network, optimiser moment and the replay: --resume goes on from them exactly), curves.png (total reward, success, episode length, collisions, distance to goal: each seed, mean ± 1 s.d.) and summary.json. --rerun or --rrd streams each seed's curves to Rerun as its episodes end. --plot-only draws the curves again from disk, without training. Training needs libtorch: build with --features train after scripts/setup-libtorch.sh.\n\nExamples:\n  acoustobots train training/paper-40x40.toml --out out/train/paper\n  acoustobots train training/uk.toml --seeds 1 --episodes 5000 --out out/uk --rrd out/uk/curves.rrd\n  acoustobots train training/paper-40x40.toml --out out/train/paper --plot-only --window 500"
    )]
    Train(cli::policy_cmds::TrainArgs),
    /// The greedy policy over fixed seeds: success, reward, steps, collisions; trajectory figure
    #[command(
        long_about = "Evaluate trained actors greedily (argmax) over N episodes with fixed seeds, as the paper's table does: success rate, mean total reward, steps and collisions. --out writes eval.json (every episode's cells) and trajectories.png (raw grid trajectories beside the line-of-sight smoothed, resampled ones, over the map). Needs no libtorch.\n\nExamples:\n  acoustobots eval out/train/seed-0/actors.safetensors --episodes 1000\n  acoustobots eval assets/policy/uk-maddpg.safetensors --map uk --out out/eval"
    )]
    Eval(cli::policy_cmds::EvalArgs),
    /// Print shell completions (bash, zsh, fish, elvish, powershell) to standard output
    #[command(
        long_about = "Print a completion script for a shell to standard output.\n\n\
Examples:\n  acoustobots completions bash > ~/.local/share/bash-completion/completions/acoustobots\n  \
acoustobots completions zsh > ~/.zfunc/_acoustobots\n  \
acoustobots completions fish > ~/.config/fish/completions/acoustobots.fish"
    )]
    Completions { shell: clap_complete::Shell },
    /// Print the man page (roff) to standard output: `acoustobots man > acoustobots.1; man ./acoustobots.1`
    Man,
}

/// The man page of the command and, after it, of each subcommand.
fn man_page() -> anyhow::Result<()> {
    let cmd = Cli::command();
    let mut out = std::io::stdout().lock();
    clap_mangen::Man::new(cmd.clone()).render(&mut out)?;
    for sub in cmd.get_subcommands().filter(|s| s.get_name() != "help") {
        let name = format!("acoustobots-{}", sub.get_name());
        clap_mangen::Man::new(sub.clone())
            .title(name)
            .render(&mut out)?;
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    // Rust ignores SIGPIPE, so printing to a reader that has gone (`… --json | head`) would
    // panic; the default ends the process quietly, as it ends `cat` (outputs are written first).
    #[cfg(unix)]
    // SAFETY: before any thread starts; SIG_DFL is a valid disposition for SIGPIPE.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(a) => cli::run_cmd::run(&a),
        Command::Show(a) => cli::show_cmd::run(&a),
        Command::Check(a) => cli::check_cmd::run(&a),
        Command::Field(a) => cli::acoustics_cmds::run_field(&a),
        Command::Trap(a) => cli::acoustics_cmds::run_trap(&a),
        Command::Solve(a) => cli::acoustics_cmds::run_solve(&a),
        Command::Map(a) => cli::map_cmd::run(&a),
        Command::Stress(a) => cli::stress_cmd::run(&a),
        Command::Merge(a) => cli::merge_cmd::run(&a),
        Command::Evaluate(a) => cli::evaluate_cmd::run(&a),
        Command::Gridworld(c) => cli::policy_cmds::run_gridworld(&c),
        Command::Train(a) => cli::policy_cmds::run_train(&a),
        Command::Eval(a) => cli::policy_cmds::run_eval(&a),
        Command::Completions { shell } => {
            let mut cmd = Cli::command();
            clap_complete::generate(shell, &mut cmd, "acoustobots", &mut std::io::stdout());
            Ok(())
        }
        Command::Man => man_page(),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<sim::lab_links::Interrupted>().is_some() => {
            eprintln!("{e}");
            std::process::ExitCode::from(130)
        }
        Err(e) => {
            // The chain of causes on one line, without a backtrace; a cause that an error's
            // own message already quotes (`… : {source}`) is not printed a second time.
            let mut msg = e.to_string();
            for cause in e.chain().skip(1) {
                let c = cause.to_string();
                if !msg.contains(&c) {
                    msg = format!("{msg}: {c}");
                }
            }
            eprintln!("error: {msg}");
            std::process::ExitCode::from(2)
        }
    }
}

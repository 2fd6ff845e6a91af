//! The steady state of the time step allocates nothing (issue 9).
//!
//! A counting global allocator counts every allocation and reallocation, on every
//! thread, while it is switched on. Each case is stepped past a warm-up, during which
//! buffers reach their working sizes, then over `MEASURED` further steps, which include
//! a reorder step (every `REORDER_INTERVAL` steps), each counted alone.
//!
//! Rayon: the steps run inside `ThreadPool::install` on a pool of two threads, so the
//! calling thread is a pool worker and rayon's jobs go through the workers' own deques
//! (whose buffers only grow in the warm-up). Driven from a thread outside the pool,
//! every parallel loop is injected into rayon's global queue, which allocates a new
//! block every few dozen jobs: measured with `ISPH_ALLOC_OUTSIDE_POOL=1`, one
//! allocation every three or four steps, all in rayon's injector. All threads are
//! counted, so nothing rayon does inside the pool is hidden.
//!
//! `ISPH_ALLOC_TRACE=N` prints a backtrace of the first N counted allocations;
//! `ISPH_ALLOC_OUTSIDE_POOL=1` drives the steps from the main thread instead (to see
//! rayon's own allocations; the test then fails).
//!
//! Its own test binary (harness = false): no other test runs while it counts.

use isph::config::parse_case;
use isph::scheme::{Simulation, REORDER_INTERVAL};
use isph::testing::{benchmark_tank, Channel};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
static TRACES_LEFT: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Set while this thread prints a trace (which allocates itself).
    static TRACING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if !COUNTING.load(Ordering::Relaxed) {
        return;
    }
    ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    if TRACES_LEFT.load(Ordering::Relaxed) > 0 && !TRACING.with(|t| t.replace(true)) {
        if TRACES_LEFT.fetch_sub(1, Ordering::Relaxed) > 0 {
            eprintln!(
                "counted allocation:\n{}",
                std::backtrace::Backtrace::force_capture()
            );
        }
        TRACING.with(|t| t.set(false));
    }
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Warm-up steps: two reorders (steps 0 and REORDER_INTERVAL) and the sizes they set.
const WARM_UP: usize = REORDER_INTERVAL + 1;
/// Counted steps: up to and including the next reorder step.
const MEASURED: usize = REORDER_INTERVAL;

/// Allocations of each counted step.
fn allocations_per_step(mut sim: Simulation) -> Vec<usize> {
    for _ in 0..WARM_UP {
        sim.advance().expect("warm-up step");
    }
    let mut counts = Vec::with_capacity(MEASURED);
    for _ in 0..MEASURED {
        ALLOCATIONS.store(0, Ordering::SeqCst);
        COUNTING.store(true, Ordering::SeqCst);
        let st = sim.advance();
        COUNTING.store(false, Ordering::SeqCst);
        st.expect("counted step");
        counts.push(ALLOCATIONS.load(Ordering::SeqCst));
    }
    assert!(
        (sim.step - MEASURED..sim.step).any(|s| s % REORDER_INTERVAL == 0),
        "the counted steps include a reorder"
    );
    counts
}

fn tank() -> Simulation {
    // Walls on three sides, a free surface on top, gravity: ghosts and detection run.
    let text = format!(
        "{}[output]\nlog_every = 0\n",
        benchmark_tank("alloc-tank", 24).toml()
    );
    Simulation::new(parse_case(&text, "alloc-tank.toml").expect("tank case"))
}

fn cylinder() -> Simulation {
    // Inlet by melting, outlet with p = 0, periodic sides, a body; at t = 0 the first
    // outlet particles recycle only later, so the warm-up runs the transfers too.
    let ch = Channel {
        name: "alloc-cylinder",
        x: [-3.0, 6.0],
        y: [-3.0, 3.0],
        inlet: Some(1.0),
        sides: "periodic",
        cylinder: Some(1.0),
        re: 40.0,
        dx: 0.2,
        t_end: 100.0,
        max_steps: None,
    };
    Simulation::new(parse_case(&ch.toml(), "alloc-cylinder.toml").expect("cylinder case"))
}

fn main() {
    if std::env::var_os("ISPH_ALLOC_TRACE").is_some() {
        TRACES_LEFT.store(
            std::env::var("ISPH_ALLOC_TRACE")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(3),
            Ordering::SeqCst,
        );
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("thread pool");
    let mut failed = false;
    for (name, make) in [("tank", tank as fn() -> Simulation), ("cylinder", cylinder)] {
        let counts = if std::env::var_os("ISPH_ALLOC_OUTSIDE_POOL").is_some() {
            // For comparison: the steps driven from a thread outside the pool.
            allocations_per_step(make())
        } else {
            pool.install(|| allocations_per_step(make()))
        };
        let total: usize = counts.iter().sum();
        println!("{name}: allocations per step after warm-up {counts:?}");
        if total != 0 {
            println!("{name}: FAILED, {total} allocations in {MEASURED} steps");
            failed = true;
        }
    }
    assert!(!failed, "the steady state must not allocate");
    println!("allocations: ok");
}

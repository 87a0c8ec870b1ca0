//! Stepping allocates nothing: a counting global allocator watches 200 VecEnv steps (no episode
//! ends in between, which record the finished episode). It counts the stepping thread's
//! allocations only: the test harness's own threads allocate when they please (a loaded machine
//! once moved 3 of theirs into the window).

mod common;
use common::*;
use nge::mjcf::Document;
use nge::sim::{Species, TaskConfig, VecEnv};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Whether this thread's allocations are counted (a const initializer: no allocation).
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

// SAFETY: forwards to the system allocator and only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTED.with(Cell::get) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn stepping_allocates_nothing() {
    for path in assets() {
        // No episode end in between (no time limit, no fall rule): an episode end pushes a record.
        let named = TaskConfig::named(task_of(&path), None).unwrap();
        let task = TaskConfig {
            episode_steps: 10_000,
            fall_fraction: 0.0,
            max_tilt_deg: 180.0,
            root_contact_falls: false,
            ..named
        };
        let s = Species::new(&Document::load(&path).unwrap(), &task).unwrap();
        let n = steps_counted(&s, &task);
        assert_eq!(n, 0, "{}: {} allocations in 200 steps", path.display(), n);
        // On a pool of two the physics runs on both threads; the stepping one still allocates nothing.
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let n = pool.install(|| steps_counted(&s, &task));
        assert_eq!(n, 0, "{} on a pool of 2: {} allocations in 200 steps", path.display(), n);
    }
}

/// The allocations of this thread in 200 steps of 4 environments (after one uncounted step).
fn steps_counted(s: &Species, task: &TaskConfig) -> usize {
    let mut env = VecEnv::new(s, task, 4, 0);
    let actions = vec![0.3f32; env.envs() * env.nu()];
    env.step(&actions);
    COUNTED.with(|c| c.set(true));
    let before = ALLOCS.load(Ordering::Relaxed);
    for _ in 0..200 {
        env.step(&actions);
    }
    let after = ALLOCS.load(Ordering::Relaxed);
    COUNTED.with(|c| c.set(false));
    after - before
}

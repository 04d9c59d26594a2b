//! Progress reporting from long stages to whoever drives the library (the command line draws
//! bars; tests and benchmarks pass [`Progress::none`]).

/// A stage of the pipeline that reports progress.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Stage {
    /// Form factor rows.
    FormFactors,
    /// Solver iterations.
    Solve,
    /// Final gather at display vertices.
    Gather,
    /// Rasterization.
    Render,
}

impl Stage {
    /// Short name for display.
    pub fn name(self) -> &'static str {
        match self {
            Stage::FormFactors => "form factors",
            Stage::Solve => "solve",
            Stage::Gather => "gather",
            Stage::Render => "render",
        }
    }
}

/// An event: a stage starts with a total, advances, or finishes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Event {
    /// Work of a stage begins; `total` units (0: not known in advance).
    Start(Stage, u64),
    /// `done` units of the stage are complete.
    Advance(Stage, u64),
    /// The stage is complete.
    Finish(Stage),
}

/// Receives progress events; cheap to pass around and to call from many threads.
#[derive(Clone, Copy)]
pub struct Progress<'a> {
    sink: Option<&'a (dyn Fn(Event) + Sync)>,
}

impl<'a> Progress<'a> {
    /// Reports nowhere.
    pub fn none() -> Self {
        Progress { sink: None }
    }

    /// Reports to a callback.
    pub fn to(sink: &'a (dyn Fn(Event) + Sync)) -> Self {
        Progress { sink: Some(sink) }
    }

    /// A stage begins.
    pub fn start(&self, stage: Stage, total: u64) {
        if let Some(s) = self.sink {
            s(Event::Start(stage, total));
        }
    }

    /// A stage advances.
    pub fn advance(&self, stage: Stage, done: u64) {
        if let Some(s) = self.sink {
            s(Event::Advance(stage, done));
        }
    }

    /// A stage ends.
    pub fn finish(&self, stage: Stage) {
        if let Some(s) = self.sink {
            s(Event::Finish(stage));
        }
    }
}

//! Replay: the fixed-capacity FIFO buffer with uniform sampling that every method trains
//! from. Step 3 puts it behind the iceoryx2 `transitions` and `sample` services.

pub mod bench;
pub mod buffer;

pub use buffer::ReplayBuffer;

//! Device → host reads, counted.
//!
//! Every read of tensor data in DIAL and COMA-DIAL goes through one function that counts it
//! per thread, so the difference of [`host_reads`] over an iteration is the number of times that
//! iteration waited for the device. On a GPU each read is a synchronization point; uploads
//! (observations, rewards, actions) are not counted, they do not wait.

use burn::tensor::Tensor;

thread_local! {
    static HOST_READS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

/// Device → host reads the trainers have made on this thread so far.
pub fn host_reads() -> u64 {
    HOST_READS.with(|c| c.get())
}

/// The elements of `t` as f32 on the host: one counted read.
pub(crate) fn read_host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    HOST_READS.with(|c| c.set(c.get() + 1));
    t.into_data()
        .try_into_vec_as::<f32>()
        .expect("the trainers' tensors are float")
}

/// Several `[1]` statistics read back in one counted read.
pub(crate) fn read_scalars(scalars: Vec<Tensor<1>>) -> Vec<f32> {
    read_host(Tensor::cat(scalars, 0))
}

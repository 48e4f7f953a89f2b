pub mod lift_sim;

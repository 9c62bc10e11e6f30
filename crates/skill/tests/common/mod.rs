pub mod refine_loop;

fn main() {
    println!("sitl");
}

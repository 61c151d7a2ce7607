fn main() {
    println!("racer: nothing here yet");
}

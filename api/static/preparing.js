// The index page on a cold start: what the workers prepare, from /readyz every 2 s. Once they
// are ready the page reloads for the feature map, unless something was typed into a form.
const banner = document.getElementById("preparing");
const text = document.getElementById("preparing-text");
let typed = false;
document.addEventListener("input", () => { typed = true; });

async function poll() {
  try {
    const r = await fetch("/readyz", { cache: "no-store" });
    const body = await r.json();
    if (r.ok) {
      if (!typed) { location.reload(); return; }
      banner.classList.add("ready");
      text.textContent = "Ready: checks start at once. Reload the page for the test part's feature map.";
      return;
    }
    text.textContent = body.detail || "preparing";
  } catch (e) {
    text.textContent = "the service does not answer: is it still running?";
  }
  setTimeout(poll, 2000);
}
setTimeout(poll, 2000);

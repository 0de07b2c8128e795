// Element lookup and creation, so the other modules build DOM without innerHTML.

export const $ = (id) => document.getElementById(id);

// el("span", { className: "dot", dataset: { status }, style: { paddingLeft } }, child, "text")
export function el(tag, props = {}, ...children) {
  const node = document.createElement(tag);
  const { dataset, style, ...rest } = props;
  Object.assign(node, rest);
  if (dataset) Object.assign(node.dataset, dataset);
  if (style) Object.assign(node.style, style);
  node.append(...children);
  return node;
}
